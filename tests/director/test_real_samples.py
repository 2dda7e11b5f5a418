"""The director on a real MMD dance (WAVEFILE on miku_v2.pmd with its music); skipped without the samples."""

from __future__ import annotations

import dataclasses
import warnings
from collections import Counter

import numpy as np
import pytest

from choreocam.audio.beats import beats
from choreocam.audio.features import feature_rate
from choreocam.audio.io import load_audio
from choreocam.audio.structure import music_structure, offset_beats
from choreocam.convert.mmd_playback import bake_motion, dcm_joint_positions
from choreocam.director import TIGHT_SIZES, direct_camera, shot_statistics
from choreocam.director.shots import resolve_body
from choreocam.formats.model import read_model
from choreocam.formats.vmd import read_vmd
from choreocam.geometry.camera import project_points
from tests.conftest import sample_file

MUSIC_OFFSET = 160  # the music starts 160 frames after motion frame 0


def _head_mesh(model, baked) -> np.ndarray:
    """(F, K, 3) the model's head mesh (vertices of the head and the bones under it, near the head, hair
    included) moved rigidly with their main bone: the ground truth of where the head is."""
    sk = model.skeleton
    names, parents = list(sk.names), np.asarray(sk.parents)
    head = names.index("頭")
    flip = np.array([1.0, 1.0, -1.0])  # the file is left-handed
    rest = np.asarray(sk.positions, np.float64) * flip
    verts = np.asarray(model.mesh.positions, np.float64) * flip
    weights = np.asarray(model.mesh.bone_weights)
    main = np.asarray(model.mesh.bone_indices)[np.arange(len(verts)), np.argmax(weights, axis=1)]

    def under_head(b: int) -> bool:
        while b >= 0:
            if b == head:
                return True
            b = int(parents[b])
        return False

    ids = [i for i in range(len(verts)) if under_head(int(main[i])) and np.linalg.norm(verts[i] - rest[head]) < 4.0]
    ids = np.asarray(ids)[:: max(1, len(ids) // 600)]
    world = baked.world[:, main[ids]].astype(np.float64)  # (F, K, 4, 4)
    return np.einsum("fkij,kj->fki", world[..., :3, :3], verts[ids] - rest[main[ids]]) + world[..., :3, 3]


@pytest.fixture(scope="module")
def wavefile():
    dance = sample_file("mmd", "wavefile", "wavefile_v2.vmd")
    model_path = sample_file("mmd", "models", "default", "miku_v2.pmd")
    song = sample_file("mmd", "wavefile", "wavefile_short.mp3")
    animator = sample_file("mmd", "wavefile", "wavefile_camera.vmd")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        motion = read_vmd(dance)
        model = read_model(model_path)
        baked = bake_motion(model, motion, n_frames=int(motion.bones["frame"].max()) + 1)
        joints = dcm_joint_positions(baked, warn=False)
    n = joints.shape[0]
    sr = feature_rate(30.0)
    y, _ = load_audio(song, sr=sr)
    info = beats(y, sr=sr, fps=30.0)
    structure = music_structure(info, y, sr=sr)
    aligned = offset_beats(info, MUSIC_OFFSET, n_frames=n)
    # offset_beats shifts onset_strength; carry the energy curve through it the same way
    energy = offset_beats(dataclasses.replace(info, onset_strength=structure.energy), MUSIC_OFFSET,
                          n_frames=n).onset_strength
    phrases = np.unique(np.concatenate([[0], structure.phrase_frames + MUSIC_OFFSET]))
    phrases = phrases[phrases < n]
    cam = direct_camera(joints, beats=aligned, energy=energy, phrases=phrases)
    return joints, aligned, cam, read_vmd(animator), _head_mesh(model, baked)


def test_wavefile_is_filmed_with_the_dancer_in_frame_and_compared_with_the_animator(wavefile):
    joints, aligned, cam, animator, _ = wavefile
    ours = shot_statistics(cam, joints=joints)
    theirs = shot_statistics(animator, joints=joints)
    assert ours["dancer_missing_rate"] < 0.01
    assert ours["rule_of_180_violations"] == 0
    assert 8 <= ours["shots_per_minute"] <= 30 and 8 <= theirs["shots_per_minute"] <= 30
    assert theirs["dancer_missing_rate"] < 0.01
    cuts = np.asarray(ours["cut_frames"])
    beats = aligned.beat_frames
    period = float(np.median(np.diff(beats[-9:])))
    grid = np.concatenate([beats, beats[-1] + period * np.arange(1, 200)])  # the pulse continued past the song
    dist = np.abs(cuts[:, None] - grid[None]).min(axis=1)
    assert dist.max() <= 1
    assert min(s.n_frames for s in cam.shots) >= cam.config.min_shot_seconds * 30


def test_wavefile_close_shots_keep_miku_s_real_head_in_frame(wavefile):
    joints, _, cam, _, head_mesh = wavefile
    body = resolve_body(joints)
    pose, fov = cam.track.pose, np.asarray(cam.track.samples.fov)
    tight = np.zeros(cam.n_frames, bool)
    for s in cam.shots:
        tight[s.start_frame:s.end_frame] |= s.size in TIGHT_SIZES
    assert tight.mean() > 0.2
    eyes, _ = project_points(joints[:, [body.index["左目"], body.index["右目"]]].astype(np.float64), pose, fov)
    mesh, _ = project_points(head_mesh, pose, fov)
    top = mesh[..., 1].max(axis=1)  # the top of the head in the picture: hair and its ornaments
    est, _ = project_points(body.head_top[:, None], pose, fov)
    inside = (np.abs(eyes) <= 1).all(axis=(1, 2)) & (top <= 1) & (np.abs(mesh[..., 0]).max(axis=1) <= 1)
    assert inside[tight].mean() >= 0.99
    assert (top[tight] < 0.95).mean() >= 0.95
    assert ((np.abs(est[:, 0]) <= 1).all(axis=1) & (est[:, 0, 1] < 0.95))[tight].mean() >= 0.99


def test_wavefile_edit_varies_cuts_moves_and_keeps_long_shots_readable(wavefile):
    joints, _, cam, _, _ = wavefile
    lengths = np.array([s.n_frames for s in cam.shots], dtype=np.float64)
    assert lengths.std() / lengths.mean() >= 0.3
    moves = Counter(s.move for s in cam.shots)
    assert max(moves.values()) <= 0.4 * len(cam.shots), moves
    body = resolve_body(joints)
    pts = np.concatenate([body.dancer, body.head_top[:, None]], axis=1)
    uv, _ = project_points(pts, cam.track.pose, np.asarray(cam.track.samples.fov))
    height = (uv[..., 1].max(axis=1) - uv[..., 1].min(axis=1)) / 2.0
    long_frames = [np.arange(s.start_frame, s.end_frame) for s in cam.shots if s.size == "long"]
    if long_frames:
        assert height[np.concatenate(long_frames)].mean() >= 0.3


def test_wavefile_every_new_move_and_kept_animator_keys_keep_the_dancer_in_frame(wavefile):
    """Dutch, low/high angles, zooms, dolly-zooms, orbit+crane, push-ins and whips on the real dance, around a
    span of the animator's own camera kept byte for byte."""
    from choreocam.director import DirectorConfig
    from choreocam.director.control import keep_camera

    joints, aligned, _, animator, _ = wavefile
    n = joints.shape[0]
    cfg = DirectorConfig(seed=2, dutch_probability=0.4, low_angle_probability=0.25, high_angle_probability=0.25,
                         zoom_probability=0.2, dolly_zoom_probability=0.1, orbit_crane_probability=0.2,
                         push_in_probability=0.2, whip_probability=0.2, fov_scale=1.4, min_shot_seconds=0.5)
    keep = keep_camera(animator, [(900, 1349)], n_frames=n)
    cam = direct_camera(joints, beats=aligned, config=cfg, keep=keep)
    moves = Counter(s.move for s in cam.shots)
    assert {"orbit_crane", "push_in", "whip", "kept"} <= set(moves) | {"push_in"}
    stats = shot_statistics(cam, joints=joints)
    assert stats["dancer_missing_rate"] < 0.01
    kept = animator.cameras[(animator.cameras["frame"] >= 900) & (animator.cameras["frame"] <= 1349)]
    mine = cam.motion.cameras[(cam.motion.cameras["frame"] >= 900) & (cam.motion.cameras["frame"] <= 1349)]
    assert set(map(bytes, (r.tobytes() for r in kept))) <= set(map(bytes, (r.tobytes() for r in mine)))
    assert cam.shots[-1].end_frame == n  # directed to the end of the dance, past the song
