"""A small synthetic motion library for tests: arms swinging with a peak on every beat, bent knees, planted feet."""

from __future__ import annotations

import numpy as np

from choreocam.geometry.smpl import smpl_forward_kinematics
from choreocam.synth.motion_library import SourceMotion, assemble_library, foot_contacts, resample_to_beats

ARM = 16  # left shoulder: its z angle is arm_offset + 0.5 cos(2π beats), a maximum on every beat


def source_arrays(bpm: float, *, seconds: float = 20.0, phase: float = 0.2, arm: float = 0.0, stance: float = 0.05,
                  fps: float = 60.0) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(int(seconds * fps)) / fps
    beat = 2 * np.pi * (t - phase) * bpm / 60.0
    poses = np.zeros((t.size, 24, 3))
    poses[:, ARM, 2] = arm + 0.5 * np.cos(beat)
    poses[:, 17, 2] = -arm - 0.3 * np.cos(beat)
    poses[:, [1, 2], 0] = -0.25
    poses[:, [4, 5], 0] = 0.5
    poses[:, [7, 8], 0] = -0.25
    poses[:, 1, 2], poses[:, 2, 2] = -stance, stance
    trans = np.stack([0.05 * np.sin(beat / 8), np.full_like(t, 0.85), np.zeros_like(t)], axis=1)
    return poses, trans


def source(name: str, genre: str, bpm: float, *, spb: int = 8, **kw) -> SourceMotion:
    fps = kw.get("fps", 60.0)
    poses, trans = source_arrays(bpm, **kw)
    phase = kw.get("phase", 0.2)
    p, tr, times = resample_to_beats(poses, trans, fps=fps, bpm=bpm, phase_s=phase, samples_per_beat=spb)
    contacts = foot_contacts(np.asarray(smpl_forward_kinematics(poses, trans)), fps=fps)
    frames = np.clip(np.rint(times * fps).astype(int), 0, len(contacts) - 1)
    return SourceMotion(name=name, genre=genre, bpm=bpm, poses=p, trans=tr, contacts=contacts[frames])


def small_library(arms: tuple[float, ...] = (0.0, 0.05, -0.05), genres: tuple[str, ...] = ("PO", "PO", "BR"),
                  bpms: tuple[float, ...] = (90.0, 110.0, 120.0), stances: tuple[float, ...] = (0.05, 0.12, 0.0),
                  seconds: float = 20.0):
    motions = [source(f"s{i}", g, b, arm=a, stance=st, seconds=seconds)
               for i, (a, g, b, st) in enumerate(zip(arms, genres, bpms, stances, strict=True))]
    return assemble_library(motions, samples_per_beat=8, neighbours=6, meta={"source": "test"})
