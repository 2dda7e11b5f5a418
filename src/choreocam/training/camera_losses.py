"""DanceCamera3D's training losses (spec ``dancecamera3d.md`` §6): reconstruction, velocity, acceleration and
body attention.

With the target x₀ and the prediction x̂₀ (both the normalised camera, (B, N, C), C = 8 polar or 7 centric),
every mean over all elements:

* ``L_rec = mean((x̂₀ − x₀)²)``, ``L_vel = mean((Δx̂₀ − Δx₀)²)``, ``L_acc = mean((Δ²x̂₀ − Δ²x₀)²)``, Δ the
  first difference along frames;
* **body attention** (§6.2): the prediction is un-normalised (each channel clipped to [−1, 1] first, as the
  reference's normalisers do — so the gradient vanishes outside the training range) and decoded to an eye
  e and axes x (right), y (up), z (facing) with :func:`decode_camera` (the ``"dcm"`` convention of
  :func:`choreocam.geometry.camera.mmd_camera_pose`); the normalised dance condition is un-normalised to
  the joints p. For every (sample, frame, joint), v = p − e, v_xz = v − (v·y)y, v_yz = v − (v·x)x and

      g_x = cos(φ̂/2)·‖v_xz‖ − v_xz·z,  g_y = cos(φ̂/2)·‖v_yz‖ − v_yz·z   (positive ⇔ outside the square pyramid)

  ``L_ba_in = mean(Jm·(relu(g_x) + relu(g_y)))`` over B × N × J with Jm the ground-truth visibility mask —
  a hinge in MMD length units that pulls joints visible in the ground truth into the predicted view —
  and ``L_ba_out = mean((1 − Jm)·relu(−g_x)·relu(−g_y))``, which would push invisible joints out.

``total = 2·L_rec + 5·L_vel + 5·L_acc + 0.0015·L_ba_in + 0·L_ba_out`` by default (:class:`CameraLossConfig`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import torch
from torch import Tensor, nn

from choreocam.core.errors import ConfigError, FormatError
from choreocam.data.dcm import DcmNormalizers
from choreocam.geometry.camera import CameraPose, camera_rotation_matrix, joint_visibility
from choreocam.training.tasks import LossOutput

__all__ = [
    "CameraLoss",
    "CameraLossConfig",
    "body_attention_terms",
    "decode_camera",
    "motion_terms",
]

CameraFormat = Literal["polar", "centric"]
_CAMERA_DIMS = {"polar": 8, "centric": 7}
#: Normaliser groups of each camera target's channels, in channel order.
_TARGET_GROUPS = {"polar": ("distance", "position", "rotation", "fov"), "centric": ("rotation", "fov", "eye")}


@dataclass(frozen=True)
class CameraLossConfig:
    """Weights of the DanceCamera3D loss terms (spec §6; the reference's training values by default)."""

    camera_format: CameraFormat = "polar"
    """Camera representation of prediction and target: ``"polar"`` (8-d) or ``"centric"`` (7-d)."""
    reconstruction_weight: float = 2.0
    """Weight of L_rec."""
    velocity_weight: float = 5.0
    """Weight of L_vel."""
    acceleration_weight: float = 5.0
    """Weight of L_acc."""
    body_attention_weight: float = 0.0015
    """Weight of the inside hinge L_ba_in (0 disables the body-attention loss: the paper's ablation)."""
    body_outside_weight: float = 0.0
    """Weight of the outside term L_ba_out (0 in the reference)."""
    clip_denormalization: bool = True
    """Clip the prediction to [−1, 1] before un-normalising it for the body-attention loss (the reference)."""

    def __post_init__(self) -> None:
        if self.camera_format not in _CAMERA_DIMS:
            raise ConfigError(
                f"CameraLossConfig.camera_format must be 'polar' or 'centric', got {self.camera_format!r}"
            )
        for f in ("reconstruction_weight", "velocity_weight", "acceleration_weight", "body_attention_weight",
                  "body_outside_weight"):
            w = getattr(self, f)
            if not (isinstance(w, int | float) and not isinstance(w, bool) and math.isfinite(w) and w >= 0):
                raise ConfigError(f"CameraLossConfig.{f} must be a finite number >= 0, got {w!r}")
        if not isinstance(self.clip_denormalization, bool):
            raise ConfigError(
                f"CameraLossConfig.clip_denormalization must be a bool, got {self.clip_denormalization!r}"
            )

    @property
    def camera_dim(self) -> int:
        return _CAMERA_DIMS[self.camera_format]

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "config") -> CameraLossConfig:
        """Rebuild a config written by :meth:`to_dict`.

        Raises:
            FormatError: not a mapping, or unknown fields.
            ConfigError: a value out of range.
        """
        if not isinstance(data, Mapping):
            raise FormatError(f"{source}: the camera loss config must be a JSON object, got {type(data).__name__}")
        unknown = sorted(set(data) - {f.name for f in dataclasses.fields(cls)})
        if unknown:
            raise FormatError(f"{source}: unknown CameraLossConfig fields {unknown}")
        return cls(**dict(data))


# -- functional core ---------------------------------------------------------------------------------
def _check_camera(camera: Tensor, camera_format: str, name: str) -> None:
    if camera_format not in _CAMERA_DIMS:
        raise ConfigError(f"camera_format must be 'polar' or 'centric', got {camera_format!r}")
    c = _CAMERA_DIMS[camera_format]
    if not isinstance(camera, Tensor) or camera.ndim < 1 or camera.shape[-1] != c:
        shape = tuple(camera.shape) if isinstance(camera, Tensor) else type(camera).__name__
        raise ConfigError(f"{name} must be a (..., {c}) tensor for the {camera_format} camera, got {shape}")


def decode_camera(camera: Tensor, *, camera_format: CameraFormat = "polar") -> tuple[CameraPose, Tensor]:
    """Un-normalised camera vectors → right-handed eye and axes (``"dcm"`` convention) and the view angle.

    Args:
        camera: (..., 8) polar ``[d, px, py, pz, rx, ry, rz, fov]`` (signed distance, left-handed interest
            point, Euler radians, vertical view angle in degrees), or (..., 7) centric
            ``[rx, ry, rz, fov, ex, ey, ez]`` (the eye right-handed).
        camera_format: ``"polar"`` or ``"centric"``.

    Returns:
        ``(pose, fov)``: a :class:`~choreocam.geometry.camera.CameraPose` of (..., 3) tensors — for polar
        ``mmd_camera_pose(d, p, r, convention="dcm")`` (eye = R·(0, 0, |d|) + (px, py, −pz)), for centric the
        given eye with the axes of R — and the (...) view angle in degrees. Differentiable.

    Raises:
        ConfigError: wrong width or format.
    """
    _check_camera(camera, camera_format, "camera")
    if camera_format == "polar":
        # = mmd_camera_pose(d, p, r, convention="dcm"), spelled out so that no torch.asarray touches the graph
        r = camera_rotation_matrix(camera[..., 4:7], convention="dcm")
        target_rh = camera[..., 1:4] * camera.new_tensor([1.0, 1.0, -1.0])
        eye = r[..., :, 2] * camera[..., 0:1].abs() + target_rh
        return CameraPose(eye=eye, x_axis=r[..., :, 0], y_axis=r[..., :, 1], z_axis=-r[..., :, 2]), camera[..., 7]
    r = camera_rotation_matrix(camera[..., 0:3], convention="dcm")
    pose = CameraPose(eye=camera[..., 4:7], x_axis=r[..., :, 0], y_axis=r[..., :, 1], z_axis=-r[..., :, 2])
    return pose, camera[..., 3]


def motion_terms(pred: Tensor, target: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """(L_rec, L_vel, L_acc) of (B, N, C) predictions against targets (module docstring); N ≥ 3.

    Raises:
        ConfigError: shapes differ or fewer than 3 frames.
    """
    if not isinstance(pred, Tensor) or not isinstance(target, Tensor) or pred.shape != target.shape:
        raise ConfigError(f"motion_terms: pred and target must be tensors of one shape, got "
                          f"{tuple(getattr(pred, 'shape', ()))} and {tuple(getattr(target, 'shape', ()))}")
    if pred.ndim < 2 or pred.shape[-2] < 3:
        raise ConfigError(f"motion_terms: need (..., frames >= 3, channels), got {tuple(pred.shape)}")
    err = pred - target
    vel = err[..., 1:, :] - err[..., :-1, :]  # Δx̂ − Δx = Δ(x̂ − x)
    acc = vel[..., 1:, :] - vel[..., :-1, :]
    return err.square().mean(), vel.square().mean(), acc.square().mean()


def body_attention_terms(joints: Tensor, pose: CameraPose, fov: Tensor, mask: Tensor) -> tuple[Tensor, Tensor]:
    """(L_ba_in, L_ba_out) of spec §6.2 (module docstring).

    Args:
        joints: (..., J, 3) right-handed joint positions.
        pose: camera pose with (..., 3) tensors.
        fov: (...) vertical view angle in degrees.
        mask: (..., J) ground-truth visibility (1 / True = visible).

    Returns:
        Two scalars: the inside hinge and the outside term, means over every (…, J) element.
    """
    if joints.ndim < 2 or joints.shape[-1] != 3:
        raise ConfigError(f"body_attention_terms: joints must be (..., J, 3), got {tuple(joints.shape)}")
    if tuple(mask.shape) != tuple(joints.shape[:-1]):
        raise ConfigError(f"body_attention_terms: mask must be {tuple(joints.shape[:-1])}, got {tuple(mask.shape)}")
    x, y, z = (a[..., None, :] for a in (pose.x_axis, pose.y_axis, pose.z_axis))
    v = joints - pose.eye[..., None, :]
    v_yz = v - (v * x).sum(-1, keepdim=True) * x
    v_xz = v - (v * y).sum(-1, keepdim=True) * y
    c = torch.cos(fov * (math.pi / 360.0))[..., None]
    g_x = c * torch.linalg.vector_norm(v_xz, dim=-1) - (v_xz * z).sum(-1)
    g_y = c * torch.linalg.vector_norm(v_yz, dim=-1) - (v_yz * z).sum(-1)
    jm = mask.to(v.dtype)
    inside = (jm * (torch.relu(g_x) + torch.relu(g_y))).mean()
    outside = ((1.0 - jm) * torch.relu(-g_x) * torch.relu(-g_y)).mean()
    return inside, outside


# -- module shell ------------------------------------------------------------------------------------
def _vector(x: Any, n: int, name: str) -> Tensor:
    t = torch.as_tensor(x.detach() if isinstance(x, Tensor) else x, dtype=torch.float32).reshape(-1)
    if t.shape[0] != n:
        raise ConfigError(f"CameraLoss: {name} must have {n} channels, got {t.shape[0]}")
    if not torch.isfinite(t).all():
        raise ConfigError(f"CameraLoss: {name} must be finite")
    return t


class CameraLoss(nn.Module):
    """The weighted DanceCamera3D loss with the min–max normalisers needed to un-normalise camera and pose.

    Un-normalisation is ``x = (clip(x′, −1, 1) − offset) / scale`` per channel
    (:class:`choreocam.data.normalize.MinMaxNormalizer`); the parameters are non-persistent buffers (they
    follow ``.to(device)``, checkpoints store the normalisers themselves).

    Args:
        config: weights and camera format.
        camera_scale, camera_offset: (C,) normaliser parameters of the camera target channels.
        pose_scale, pose_offset: (3·J,) normaliser parameters of the dance condition (joint-major xyz).
    """

    def __init__(self, config: CameraLossConfig, *, camera_scale: Any, camera_offset: Any, pose_scale: Any,
                 pose_offset: Any) -> None:
        super().__init__()
        if not isinstance(config, CameraLossConfig):
            raise ConfigError(f"CameraLoss needs a CameraLossConfig, got {type(config).__name__}")
        self.config = config
        c = config.camera_dim
        cs, co = _vector(camera_scale, c, "camera_scale"), _vector(camera_offset, c, "camera_offset")
        ps = torch.as_tensor(pose_scale.detach() if isinstance(pose_scale, Tensor) else pose_scale,
                             dtype=torch.float32).reshape(-1)
        if ps.shape[0] == 0 or ps.shape[0] % 3:
            raise ConfigError(f"CameraLoss: pose_scale must have 3·J channels, got {ps.shape[0]}")
        po = _vector(pose_offset, ps.shape[0], "pose_offset")
        ps = _vector(ps, ps.shape[0], "pose_scale")
        if (cs == 0).any() or (ps == 0).any():
            raise ConfigError("CameraLoss: normaliser scales must be non-zero")
        self.register_buffer("camera_scale", cs, persistent=False)
        self.register_buffer("camera_offset", co, persistent=False)
        self.register_buffer("pose_scale", ps, persistent=False)
        self.register_buffer("pose_offset", po, persistent=False)

    @classmethod
    def from_normalizers(cls, config: CameraLossConfig, normalizers: DcmNormalizers) -> CameraLoss:
        """The loss for the six DCM normalisers (:class:`choreocam.data.dcm.DcmNormalizers`)."""
        groups = [getattr(normalizers, g) for g in _TARGET_GROUPS[config.camera_format]]
        scale = torch.cat([torch.as_tensor(n.scale) for n in groups])
        offset = torch.cat([torch.as_tensor(n.offset) for n in groups])
        return cls(config, camera_scale=scale, camera_offset=offset,
                   pose_scale=torch.as_tensor(normalizers.pose.scale),
                   pose_offset=torch.as_tensor(normalizers.pose.offset))

    @property
    def n_joints(self) -> int:
        return int(self.pose_scale.shape[0]) // 3

    def denormalize_camera(self, camera: Tensor) -> Tensor:
        """(..., C) normalised camera → raw values (clipped to [−1, 1] first when the config says so)."""
        if self.config.clip_denormalization:
            camera = camera.clamp(-1.0, 1.0)
        return (camera - self.camera_offset.to(camera.dtype)) / self.camera_scale.to(camera.dtype)

    def denormalize_pose(self, pose: Tensor) -> Tensor:
        """(..., 3·J) normalised dance condition → (..., J, 3) joint positions (always clipped, as the reference)."""
        raw = (pose.clamp(-1.0, 1.0) - self.pose_offset.to(pose.dtype)) / self.pose_scale.to(pose.dtype)
        return raw.unflatten(-1, (self.n_joints, 3))

    def forward(self, pred: Tensor, target: Tensor, *, pose: Tensor, mask: Tensor) -> LossOutput:
        """The loss of one batch.

        Args:
            pred: (B, N, C) predicted clean camera x̂₀ (normalised).
            target: (B, N, C) ground-truth camera x₀ (normalised).
            pose: (B, N, 3·J) normalised dance condition.
            mask: (B, N, J) ground-truth joint visibility.

        Returns:
            :class:`~choreocam.training.tasks.LossOutput`: ``total`` (weighted sum), unweighted ``terms``
            ``reconstruction``, ``velocity``, ``acceleration``, ``body_attention``, ``body_outside``, and
            ``metrics["visible_kept"]``: the fraction of ground-truth-visible joints the prediction sees.

        Raises:
            ConfigError: shapes that do not fit.
        """
        cfg = self.config
        _check_camera(pred, cfg.camera_format, "pred")
        if pred.ndim != 3:
            raise ConfigError(f"CameraLoss: pred must be (B, N, {cfg.camera_dim}), got {tuple(pred.shape)}")
        if not isinstance(target, Tensor) or target.shape != pred.shape:
            raise ConfigError(f"CameraLoss: target must have the shape of pred {tuple(pred.shape)}, "
                              f"got {tuple(getattr(target, 'shape', ()))}")
        b, n, _ = pred.shape
        j = self.n_joints
        if not isinstance(pose, Tensor) or tuple(pose.shape) != (b, n, 3 * j):
            raise ConfigError(f"CameraLoss: pose must be ({b}, {n}, {3 * j}), got {tuple(getattr(pose, 'shape', ()))}")
        if not isinstance(mask, Tensor) or tuple(mask.shape) != (b, n, j):
            raise ConfigError(f"CameraLoss: mask must be ({b}, {n}, {j}), got {tuple(getattr(mask, 'shape', ()))}")
        rec, vel, acc = motion_terms(pred, target)
        cam_pose, fov = decode_camera(self.denormalize_camera(pred), camera_format=cfg.camera_format)
        joints = self.denormalize_pose(pose.to(pred.dtype))
        inside, outside = body_attention_terms(joints, cam_pose, fov, mask)
        total = (cfg.reconstruction_weight * rec + cfg.velocity_weight * vel + cfg.acceleration_weight * acc
                 + cfg.body_attention_weight * inside + cfg.body_outside_weight * outside)
        with torch.no_grad():
            seen = joint_visibility(joints.detach(), CameraPose(*(a.detach() for a in (
                cam_pose.eye, cam_pose.x_axis, cam_pose.y_axis, cam_pose.z_axis))), fov.detach())
            gt = mask.bool()
            kept = (seen & gt).sum().to(pred.dtype) / gt.sum().clamp(min=1).to(pred.dtype)
        terms = {"reconstruction": rec, "velocity": vel, "acceleration": acc, "body_attention": inside,
                 "body_outside": outside}
        return LossOutput(total=total, terms=terms, metrics={"visible_kept": kept})
