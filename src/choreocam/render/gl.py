"""The headless OpenGL renderer: an offscreen context (EGL, e.g. Mesa's llvmpipe on the CPU), skinned meshes,
capsule skeletons, a floor grid and line overlays, read back as RGB frames.

moderngl is imported only when a :class:`Renderer` is made; without it, or without an OpenGL 3.3
driver, :func:`create_context` raises :class:`~choreocam.core.errors.MissingDependencyError` saying
what to install. Skinning (linear blend, four weights) runs in the vertex shader from a float
texture of skinning matrices, so a frame costs one small upload per drawn dancer. Shading is
toon-like: the base colour (material colour × texture) is lit fully on the side facing the light
and by a cool shadow tint on the other, with a soft terminator, plus a faint rim light.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from choreocam.core.errors import ConfigError, MissingDependencyError
from choreocam.render.assets import MeshAsset, SkeletonAsset
from choreocam.render.views import ViewSpec

__all__ = ["INSTALL_HINT", "Renderer", "create_context", "gl_available"]

#: What to install for rendering, quoted in errors (and in the README).
INSTALL_HINT = ("rendering needs moderngl (pip install moderngl) and an OpenGL 3.3 driver; on a machine "
                "without a GPU install Mesa's software renderer: apt-get install libegl1 libgl1-mesa-dri")

BACKGROUND = (0.16, 0.17, 0.20)
#: Direction towards the key light (right-handed, from front-left above, like MMD's default light).
TO_LIGHT = (-0.45, 0.80, 0.40)

_MESH_VS = """
#version 330
uniform mat4 u_view_proj;
uniform sampler2D u_bones;
in vec3 in_pos;
in vec3 in_normal;
in vec2 in_uv;
in ivec4 in_joints;
in vec4 in_weights;
out vec3 v_normal;
out vec2 v_uv;
out vec3 v_world;
mat4 bone(int b) {
    return mat4(texelFetch(u_bones, ivec2(0, b), 0), texelFetch(u_bones, ivec2(1, b), 0),
                texelFetch(u_bones, ivec2(2, b), 0), texelFetch(u_bones, ivec2(3, b), 0));
}
void main() {
    mat4 m = in_weights.x * bone(in_joints.x) + in_weights.y * bone(in_joints.y)
           + in_weights.z * bone(in_joints.z) + in_weights.w * bone(in_joints.w);
    vec4 w = m * vec4(in_pos, 1.0);
    v_world = w.xyz;
    v_normal = mat3(m) * in_normal;
    v_uv = in_uv;
    gl_Position = u_view_proj * w;
}
"""

_SHADE = """
uniform vec3 u_to_light;
uniform vec3 u_eye;
vec3 shade(vec3 base, vec3 n, vec3 world) {
    n = normalize(n);
    if (!gl_FrontFacing) n = -n;
    float lit = smoothstep(-0.25, 0.30, dot(n, u_to_light));
    vec3 col = base * mix(vec3(0.70, 0.70, 0.80), vec3(1.0), lit);
    vec3 v = normalize(u_eye - world);
    float rim = pow(1.0 - clamp(dot(n, v), 0.0, 1.0), 4.0);
    return min(col + 0.12 * rim, vec3(1.0));
}
"""

_MESH_FS = """
#version 330
uniform vec4 u_colour;
uniform bool u_textured;
uniform sampler2D u_texture;
in vec3 v_normal;
in vec2 v_uv;
in vec3 v_world;
out vec4 f_colour;
""" + _SHADE + """
void main() {
    vec4 base = u_colour;
    if (u_textured) base *= texture(u_texture, v_uv);
    if (base.a < 0.01) discard;
    f_colour = vec4(shade(base.rgb, v_normal, v_world), base.a);
}
"""

_INST_VS = """
#version 330
uniform mat4 u_view_proj;
in vec3 in_pos;
in vec3 in_normal;
in vec4 in_m0;
in vec4 in_m1;
in vec4 in_m2;
in vec4 in_m3;
in vec3 in_colour;
out vec3 v_normal;
out vec3 v_world;
out vec3 v_colour;
void main() {
    mat4 m = mat4(in_m0, in_m1, in_m2, in_m3);
    vec4 w = m * vec4(in_pos, 1.0);
    v_world = w.xyz;
    v_normal = mat3(m) * in_normal;
    v_colour = in_colour;
    gl_Position = u_view_proj * w;
}
"""

_INST_FS = """
#version 330
in vec3 v_normal;
in vec3 v_world;
in vec3 v_colour;
out vec4 f_colour;
""" + _SHADE + """
void main() {
    f_colour = vec4(shade(v_colour, v_normal, v_world), 1.0);
}
"""

_FLOOR_VS = """
#version 330
uniform mat4 u_view_proj;
uniform float u_extent;
in vec2 in_xz;
out vec2 v_xz;
void main() {
    v_xz = in_xz * u_extent;
    gl_Position = u_view_proj * vec4(v_xz.x, 0.0, v_xz.y, 1.0);
}
"""

_FLOOR_FS = """
#version 330
uniform float u_extent;
uniform vec3 u_background;
in vec2 v_xz;
out vec4 f_colour;
float grid(vec2 p, float step) {
    vec2 g = abs(fract(p / step - 0.5) - 0.5) / fwidth(p / step);
    return 1.0 - clamp(min(g.x, g.y), 0.0, 1.0);
}
void main() {
    vec3 floor_colour = vec3(0.25, 0.26, 0.29);
    float minor = grid(v_xz, 5.0);
    float major = grid(v_xz, 25.0);
    vec3 col = mix(floor_colour, vec3(0.38, 0.39, 0.43), minor * 0.8);
    col = mix(col, vec3(0.50, 0.51, 0.56), major);
    vec2 axis = abs(v_xz) / fwidth(v_xz);
    col = mix(col, vec3(0.66, 0.46, 0.44), 1.0 - clamp(axis.y, 0.0, 1.0));  // x axis (z = 0), muted red
    col = mix(col, vec3(0.44, 0.52, 0.62), 1.0 - clamp(axis.x, 0.0, 1.0));  // z axis (x = 0), muted blue
    float fade = smoothstep(0.55, 1.0, length(v_xz) / u_extent);
    f_colour = vec4(mix(col, u_background, fade), 1.0);
}
"""

_LINE_VS = """
#version 330
uniform mat4 u_view_proj;
in vec3 in_pos;
in vec3 in_colour;
out vec3 v_colour;
void main() {
    v_colour = in_colour;
    gl_Position = u_view_proj * vec4(in_pos, 1.0);
}
"""

_LINE_FS = """
#version 330
in vec3 v_colour;
out vec4 f_colour;
void main() { f_colour = vec4(v_colour, 1.0); }
"""


def gl_available() -> tuple[bool, str]:
    """Whether an offscreen OpenGL 3.3 context can be made here, and why not."""
    try:
        ctx = create_context()
    except MissingDependencyError as exc:
        return False, str(exc)
    ctx.release()
    return True, ""


def create_context() -> Any:
    """A standalone (offscreen) moderngl context: EGL first (no display needed), then the platform default.

    Raises:
        MissingDependencyError: moderngl is not installed or no OpenGL 3.3 driver could be loaded
            (:data:`INSTALL_HINT` says what to install).
    """
    try:
        import moderngl
    except ImportError as exc:
        raise MissingDependencyError(INSTALL_HINT) from exc
    errors = []
    for kwargs in ({"backend": "egl"}, {}):
        try:
            return moderngl.create_standalone_context(require=330, **kwargs)
        except Exception as exc:  # noqa: BLE001 - glcontext raises bare Exceptions for missing libraries
            errors.append(f"{kwargs.get('backend', 'default')}: {exc}")
    raise MissingDependencyError(f"{INSTALL_HINT} (could not create an OpenGL context: {'; '.join(errors)})")


def _unit_cylinder(segments: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """Radius 1, z from 0 to 1, open ends: (N, 6) interleaved position+normal triangle list."""
    a = np.linspace(0.0, 2.0 * math.pi, segments + 1)
    c, s = np.cos(a), np.sin(a)
    out = []
    for i in range(segments):
        p = [(c[i], s[i], 0.0), (c[i + 1], s[i + 1], 0.0), (c[i + 1], s[i + 1], 1.0), (c[i], s[i], 1.0)]
        for k in (0, 1, 2, 0, 2, 3):
            x, y, z = p[k]
            out.append((x, y, z, x, y, 0.0))
    return np.asarray(out, np.float32), np.arange(len(out))


def _unit_sphere(rings: int = 8, segments: int = 12) -> np.ndarray:
    """Radius 1 UV sphere: (N, 6) interleaved position+normal triangle list, counter-clockwise outside."""
    th = np.linspace(0.0, math.pi, rings + 1)
    ph = np.linspace(0.0, 2.0 * math.pi, segments + 1)

    def p(i: int, j: int) -> tuple[float, float, float]:
        return (math.sin(th[i]) * math.cos(ph[j]), math.cos(th[i]), -math.sin(th[i]) * math.sin(ph[j]))

    out = []
    for i in range(rings):
        for j in range(segments):
            a, b, c, d = p(i, j), p(i + 1, j), p(i + 1, j + 1), p(i, j + 1)
            for v in (a, b, c, a, c, d):
                out.append((*v, *v))
    tri = np.asarray(out, np.float32).reshape(-1, 3, 6)
    p0, p1, p2 = tri[:, 0, :3], tri[:, 1, :3], tri[:, 2, :3]
    inward = np.einsum("ij,ij->i", np.cross(p1 - p0, p2 - p0), p0 + p1 + p2) < 0
    tri[inward] = tri[inward][:, [0, 2, 1]]
    return tri.reshape(-1, 6)


class Renderer:
    """Draws one dancer (a :class:`MeshAsset` or a :class:`SkeletonAsset`) into RGB frames.

    Args:
        width, height: size of one view panel in pixels; a frame with ``k`` views is ``k·width`` wide.
        dancer: what to draw.
        views: panels per frame (1 or 2).
        samples: multisample anti-aliasing samples (0 or 1 for none).

    Raises:
        MissingDependencyError: no OpenGL (see :func:`create_context`).
        ConfigError: bad sizes.
    """

    def __init__(self, width: int, height: int, dancer: MeshAsset | SkeletonAsset, *, views: int = 1,
                 samples: int = 4) -> None:
        for name, v in (("width", width), ("height", height)):
            if isinstance(v, bool) or int(v) != v or not 16 <= v <= 8192:
                raise ConfigError(f"render {name} must be a whole number of pixels in 16..8192, got {v!r}")
        if views not in (1, 2):
            raise ConfigError(f"a frame has 1 or 2 views, got {views!r}")
        self.width, self.height, self.n_views = int(width), int(height), int(views)
        self.ctx = create_context()
        ctx = self.ctx
        size = (self.width * self.n_views, self.height)
        samples = int(samples) if samples and samples > 1 else 0
        samples = min(samples, ctx.max_samples) if samples else 0
        self._fbo = ctx.framebuffer(color_attachments=[ctx.renderbuffer(size, 4, samples=samples)],
                                    depth_attachment=ctx.depth_renderbuffer(size, samples=samples))
        self._resolve = ctx.framebuffer(color_attachments=[ctx.renderbuffer(size, 4)]) if samples else self._fbo
        self._buffer = bytearray(size[0] * size[1] * 3)
        self._dancer = dancer
        self._programs: list[Any] = []
        self._build_floor()
        self._build_lines()
        if isinstance(dancer, MeshAsset):
            self._build_mesh(dancer)
        elif isinstance(dancer, SkeletonAsset):
            self._build_skeleton(dancer)
        else:
            raise ConfigError(f"the renderer draws a MeshAsset or a SkeletonAsset, got {type(dancer).__name__}")

    # -- GPU resources -----------------------------------------------------------------------------
    def _program(self, vs: str, fs: str) -> Any:
        prog = self.ctx.program(vertex_shader=vs, fragment_shader=fs)
        self._programs.append(prog)
        return prog

    def _build_floor(self) -> None:
        self._floor_prog = self._program(_FLOOR_VS, _FLOOR_FS)
        quad = np.array([-1, -1, 1, -1, 1, 1, -1, -1, 1, 1, -1, 1], np.float32)
        self._floor_vao = self.ctx.vertex_array(self._floor_prog, [(self.ctx.buffer(quad.tobytes()), "2f", "in_xz")])
        self._floor_prog["u_background"].value = BACKGROUND
        self.floor_extent = 120.0

    def _build_lines(self) -> None:
        self._line_prog = self._program(_LINE_VS, _LINE_FS)
        self._line_capacity = 0
        self.line_width = 2.0
        self._line_vbo = None
        self._line_vao = None

    def _build_mesh(self, mesh: MeshAsset) -> None:
        ctx = self.ctx
        self._mesh_prog = prog = self._program(_MESH_VS, _MESH_FS)
        verts = np.concatenate([mesh.positions, mesh.normals, mesh.uvs], axis=1).astype(np.float32)
        self._mesh_vbo = ctx.buffer(np.ascontiguousarray(verts).tobytes())
        self._mesh_jbo = ctx.buffer(np.ascontiguousarray(mesh.joints, np.int32).tobytes())
        self._mesh_wbo = ctx.buffer(np.ascontiguousarray(mesh.weights, np.float32).tobytes())
        self._mesh_ibo = ctx.buffer(np.ascontiguousarray(mesh.faces, np.int32).tobytes())
        self._mesh_vao = ctx.vertex_array(prog, [
            (self._mesh_vbo, "3f 3f 2f", "in_pos", "in_normal", "in_uv"),
            (self._mesh_jbo, "4i", "in_joints"),
            (self._mesh_wbo, "4f", "in_weights"),
        ], index_buffer=self._mesh_ibo, index_element_size=4)
        self._bones = ctx.texture((4, max(mesh.n_bones, 1)), 4, dtype="f4")
        self._bones.filter = (0x2600, 0x2600)  # GL_NEAREST
        self._textures: list[Any] = []
        for m in mesh.materials:
            if m.texture is None:
                self._textures.append(None)
                continue
            h, w = m.texture.shape[:2]
            tex = ctx.texture((w, h), 4, np.ascontiguousarray(m.texture).tobytes())
            tex.build_mipmaps()
            tex.repeat_x = tex.repeat_y = True
            self._textures.append(tex)
        prog["u_bones"].value = 0

    def _build_skeleton(self, sk: SkeletonAsset) -> None:
        ctx = self.ctx
        self._inst_prog = prog = self._program(_INST_VS, _INST_FS)
        cyl, _ = _unit_cylinder()
        sph = _unit_sphere()
        child, parent = sk.bones()
        self._sk_child, self._sk_parent = child, parent
        colours = sk.colours()
        self._cyl_n = len(child)
        self._sph_n = sk.joints.shape[1]
        self._cyl_inst = ctx.buffer(reserve=max(self._cyl_n, 1) * 16 * 4)
        self._sph_inst = ctx.buffer(reserve=max(self._sph_n, 1) * 16 * 4)
        self._cyl_col = ctx.buffer(np.ascontiguousarray(colours[child] if len(child) else colours[:1]).tobytes())
        self._sph_col = ctx.buffer(np.ascontiguousarray(colours).tobytes())
        self._cyl_vao = ctx.vertex_array(prog, [
            (ctx.buffer(cyl.tobytes()), "3f 3f", "in_pos", "in_normal"),
            (self._cyl_inst, "4f 4f 4f 4f/i", "in_m0", "in_m1", "in_m2", "in_m3"),
            (self._cyl_col, "3f/i", "in_colour"),
        ])
        self._cyl_verts = cyl.shape[0]
        self._sph_vao = ctx.vertex_array(prog, [
            (ctx.buffer(sph.tobytes()), "3f 3f", "in_pos", "in_normal"),
            (self._sph_inst, "4f 4f 4f 4f/i", "in_m0", "in_m1", "in_m2", "in_m3"),
            (self._sph_col, "3f/i", "in_colour"),
        ])
        self._sph_verts = sph.shape[0]

    # -- per frame ---------------------------------------------------------------------------------
    def _set_common(self, prog: Any, view_proj: np.ndarray, eye: np.ndarray) -> None:
        prog["u_view_proj"].write(np.ascontiguousarray(view_proj.T, np.float32).tobytes())
        if "u_to_light" in prog:
            light = np.asarray(TO_LIGHT, np.float64)
            prog["u_to_light"].value = tuple(light / np.linalg.norm(light))
            prog["u_eye"].value = tuple(float(e) for e in eye)

    def _upload_pose(self, pose: np.ndarray) -> None:
        if isinstance(self._dancer, MeshAsset):
            skin = np.asarray(pose, np.float32)
            if skin.shape != (self._dancer.n_bones, 4, 4):
                raise ConfigError(f"expected ({self._dancer.n_bones}, 4, 4) skinning matrices, got {skin.shape}")
            self._bones.write(np.ascontiguousarray(np.swapaxes(skin, -1, -2)).tobytes())
            return
        joints = np.asarray(pose, np.float64)
        r = self._dancer.radius
        a, b = joints[self._sk_child], joints[self._sk_parent]
        self._cyl_inst.write(_segment_matrices(b, a, r).tobytes())
        sph = np.zeros((joints.shape[0], 4, 4))
        sph[:, 0, 0] = sph[:, 1, 1] = sph[:, 2, 2] = r * 1.25
        sph[:, :3, 3] = joints
        sph[:, 3, 3] = 1.0
        self._sph_inst.write(np.ascontiguousarray(np.swapaxes(sph, -1, -2), np.float32).tobytes())

    def _draw_dancer(self, view_proj: np.ndarray, eye: np.ndarray) -> None:
        ctx = self.ctx
        if isinstance(self._dancer, MeshAsset):
            prog = self._mesh_prog
            self._set_common(prog, view_proj, eye)
            self._bones.use(0)
            for m, tex in zip(self._dancer.materials, self._textures, strict=True):
                if m.double_sided:
                    ctx.disable(self._moderngl.CULL_FACE)
                else:
                    ctx.enable(self._moderngl.CULL_FACE)
                prog["u_colour"].value = tuple(float(c) for c in m.colour)
                prog["u_textured"].value = tex is not None
                if tex is not None:
                    tex.use(1)
                    prog["u_texture"].value = 1
                self._mesh_vao.render(self._moderngl.TRIANGLES, vertices=3 * m.n_faces, first=3 * m.first_face)
            ctx.disable(self._moderngl.CULL_FACE)
            return
        self._set_common(self._inst_prog, view_proj, eye)
        ctx.enable(self._moderngl.CULL_FACE)
        if self._cyl_n:
            self._cyl_vao.render(self._moderngl.TRIANGLES, vertices=self._cyl_verts, instances=self._cyl_n)
        self._sph_vao.render(self._moderngl.TRIANGLES, vertices=self._sph_verts, instances=self._sph_n)
        ctx.disable(self._moderngl.CULL_FACE)

    def _draw_lines(self, view_proj: np.ndarray, lines: np.ndarray, colours: np.ndarray | None) -> None:
        lines = np.asarray(lines, np.float32).reshape(-1, 2, 3)
        if lines.shape[0] == 0:
            return
        col = (np.ones((lines.shape[0], 3), np.float32) if colours is None
               else np.asarray(colours, np.float32).reshape(-1, 3))
        data = np.concatenate([lines, np.repeat(col[:, None, :], 2, axis=1)], axis=2).reshape(-1, 6)
        nbytes = data.nbytes
        if nbytes > self._line_capacity:
            self._line_capacity = max(nbytes, 2 * self._line_capacity, 4096)
            self._line_vbo = self.ctx.buffer(reserve=self._line_capacity, dynamic=True)
            self._line_vao = self.ctx.vertex_array(self._line_prog,
                                                   [(self._line_vbo, "3f 3f", "in_pos", "in_colour")])
        self._line_vbo.write(np.ascontiguousarray(data).tobytes())
        self._line_prog["u_view_proj"].write(np.ascontiguousarray(view_proj.T, np.float32).tobytes())
        self.ctx.line_width = self.line_width
        self._line_vao.render(self._moderngl.LINES, vertices=2 * lines.shape[0])
        self.ctx.line_width = 1.0

    @property
    def _moderngl(self) -> Any:
        import moderngl

        return moderngl

    def render(self, pose: np.ndarray, views: list[ViewSpec]) -> np.ndarray:
        """Draw one frame: the dancer in ``pose`` seen through each view, side by side.

        Args:
            pose: (B, 4, 4) skinning matrices (:func:`~choreocam.render.assets.skin_matrices`) for a
                mesh, or (J, 3) joint positions for a skeleton.
            views: ``n_views`` panels, left to right.

        Returns:
            (height, n_views · width, 3) uint8 RGB, top row first. The array is reused by the next call.
        """
        if len(views) != self.n_views:
            raise ConfigError(f"this renderer draws {self.n_views} view(s) per frame, got {len(views)}")
        mgl = self._moderngl
        ctx = self.ctx
        self._upload_pose(pose)
        self._fbo.use()
        ctx.viewport = (0, 0, self.width * self.n_views, self.height)
        self._fbo.clear(*BACKGROUND, 1.0)
        ctx.enable(mgl.DEPTH_TEST)
        ctx.enable(mgl.BLEND)
        ctx.blend_func = mgl.SRC_ALPHA, mgl.ONE_MINUS_SRC_ALPHA
        for k, spec in enumerate(views):
            ctx.viewport = (k * self.width, 0, self.width, self.height)
            view_proj = np.asarray(spec.projection, np.float64) @ np.asarray(spec.view, np.float64)
            eye = -np.asarray(spec.view, np.float64)[:3, :3].T @ np.asarray(spec.view, np.float64)[:3, 3]
            if spec.draw_floor:
                self._floor_prog["u_view_proj"].write(np.ascontiguousarray(view_proj.T, np.float32).tobytes())
                self._floor_prog["u_extent"].value = self.floor_extent
                self._floor_vao.render(mgl.TRIANGLES)
            self._draw_dancer(view_proj, eye)
            if spec.lines is not None:
                self._draw_lines(view_proj, spec.lines, spec.line_colours)
        if self._resolve is not self._fbo:
            ctx.copy_framebuffer(self._resolve, self._fbo)
        self._resolve.read_into(self._buffer, components=3)
        frame = np.frombuffer(self._buffer, np.uint8).reshape(self.height, self.width * self.n_views, 3)
        return frame[::-1]

    def release(self) -> None:
        """Free the OpenGL context and everything in it."""
        if getattr(self, "ctx", None) is not None:
            self.ctx.release()
            self.ctx = None

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def _segment_matrices(a: np.ndarray, b: np.ndarray, radius: float) -> np.ndarray:
    """(N, 4, 4) float32 column-major instance matrices mapping the unit cylinder onto segments a→b."""
    d = b - a
    length = np.linalg.norm(d, axis=-1)
    z = d / np.maximum(length, 1e-9)[:, None]
    helper = np.where(np.abs(z[:, 1:2]) < 0.9, np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0]))
    x = np.cross(helper, z)
    x /= np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-12)
    y = np.cross(z, x)
    m = np.zeros((a.shape[0], 4, 4))
    m[:, :3, 0] = x * radius
    m[:, :3, 1] = y * radius
    m[:, :3, 2] = z * length[:, None]
    m[:, :3, 3] = a
    m[:, 3, 3] = 1.0
    return np.ascontiguousarray(np.swapaxes(m, -1, -2), np.float32)
