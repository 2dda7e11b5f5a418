"""Synthetic dancers and beat grids for the director tests (built in code, no real data)."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from choreocam.audio.beats import BeatInfo
from choreocam.convert.mannequin import build_mannequin
from choreocam.convert.mmd_playback import bake_motion, dcm_joint_positions
from choreocam.formats.vmd import VmdMotion
from choreocam.geometry.skeletons import DCM_JOINTS

FPS = 30.0


@lru_cache(maxsize=1)
def rest_pose() -> np.ndarray:
    """(60, 3) the mannequin's rest pose in DCM joint order, feet on the floor at the origin."""
    baked = bake_motion(build_mannequin(), VmdMotion.new(), n_frames=1)
    return dcm_joint_positions(baked, warn=False)[0].astype(np.float64)


def _rot_y(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def _rot_z(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def synthetic_dance(n_frames: int, *, seed: int = 0, radius: float = 6.0, jumps: bool = True,
                    spin: bool = True, arm_hz: float = 2.0) -> np.ndarray:
    """(F, 60, 3) a dancer who walks a loop, turns (with a fast spin), jumps and swings her arms fast."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames) / FPS
    rest = rest_pose()
    arms = [i for i, n in enumerate(DCM_JOINTS) if n.startswith(("左", "右")) and
            not n.startswith(("左足", "右足", "左ひざ", "右ひざ", "左つま先", "右つま先", "左目", "右目"))]
    left = [i for i in arms if DCM_JOINTS[i].startswith("左") and DCM_JOINTS[i] not in ("左肩P", "左肩")]
    right = [i for i in arms if DCM_JOINTS[i].startswith("右") and DCM_JOINTS[i] not in ("右肩P", "右肩")]
    pose = np.repeat(rest[None], n_frames, axis=0)
    phase = rng.uniform(0, 2 * np.pi)
    for idx, shoulder, sign in ((left, DCM_JOINTS.index("左腕"), 1.0), (right, DCM_JOINTS.index("右腕"), -1.0)):
        swing = -sign * 1.0 + 0.9 * np.sin(2 * np.pi * arm_hz * t + phase + (0 if sign > 0 else np.pi))
        r = _rot_z(swing)  # arms from T-pose down to the sides and up again, fast
        off = rest[idx] - rest[shoulder]
        pose[:, idx] = rest[shoulder] + np.einsum("fij,kj->fki", r, off)
    # facing: a slow turn plus, optionally, a fast spin in the middle
    yaw = 0.6 * np.sin(2 * np.pi * t / 9.0)
    if spin:
        mid = n_frames / FPS / 2
        yaw = yaw + 2 * np.pi * np.clip((t - mid) / 0.8, 0, 1)
    pose = np.einsum("fij,fkj->fki", _rot_y(yaw), pose)
    # travel: a loop on the floor
    ang = 2 * np.pi * t / 20.0
    pose[:, :, 0] += radius * np.sin(ang)[:, None]
    pose[:, :, 2] += radius * (1 - np.cos(ang))[:, None] * 0.5
    if jumps:
        hop = np.maximum(0.0, np.sin(2 * np.pi * t / 1.0)) ** 2 * 2.5 * (np.sin(2 * np.pi * t / 7.0) > 0.3)
        pose[:, :, 1] += hop[:, None]
    return pose


def beat_grid(n_frames: int, *, bpm: float = 120.0, first: int = 6, loud_from: float = 0.5,
              beats_per_bar: int = 4) -> BeatInfo:
    """A BeatInfo with regular beats, every ``beats_per_bar``-th a downbeat, louder from ``loud_from`` × the song."""
    period = 60.0 * FPS / bpm
    frames = np.round(np.arange(first, n_frames, period)).astype(np.int64)
    frames = frames[frames < n_frames]
    onset = np.full(n_frames, 0.2, np.float32)
    onset[frames] = 1.0
    loud = np.arange(n_frames) >= int(loud_from * n_frames)
    onset[loud] *= 3.0
    return BeatInfo(beat_frames=frames, downbeat_frames=frames[::beats_per_bar], tempo=bpm,
                    onset_strength=onset, fps=FPS)
