"""Tests of choreocam.synth.library_dancer: determinism, beats on beats, smooth transitions, planted feet."""

from __future__ import annotations

import numpy as np
import pytest

from choreocam.core.errors import ConfigError
from choreocam.synth.library_dancer import LibraryDancerOptions, library_dance
from choreocam.synth.motion_library import BAR_BEATS
from tests.synth._library import ARM, small_library

BEATS = 0.3 + 0.6 * np.arange(40)  # 100 BPM
DURATION = 24.0


@pytest.fixture(scope="module")
def lib():
    return small_library()


def _dance(lib, **kw):
    opts = {"fps": 60.0, "seed": 0, **kw}
    return library_dance(lib, beat_times=BEATS, downbeat_times=BEATS[::4], duration_s=DURATION,
                         sections=[(0.0, 12.0, 0.2), (12.0, DURATION, 0.9)], options=LibraryDancerOptions(**opts))


def test_deterministic_per_seed(lib):
    a, b, c = _dance(lib, seed=4), _dance(lib, seed=4), _dance(lib, seed=5)
    assert np.array_equal(a.poses, b.poses) and np.array_equal(a.trans, b.trans)
    assert [x.library_bar for x in a.clips] == [x.library_bar for x in b.clips]
    assert not np.array_equal(a.poses, c.poses)
    assert a.n_frames == int(DURATION * 60) and a.poses.shape == (a.n_frames, 24, 3)


def test_motion_beats_land_on_the_song_beats(lib):
    d = _dance(lib)
    angle = d.poses[:, ARM, 2]  # peaks on every beat of its source
    peaks = np.flatnonzero((angle[1:-1] >= angle[:-2]) & (angle[1:-1] >= angle[2:])) + 1
    beats = np.rint(BEATS[(BEATS > 0.1) & (BEATS < DURATION - 0.1)] * 60).astype(int)
    dist = np.abs(beats[:, None] - peaks[None, :]).min(axis=1)
    assert dist.max() <= 1, dist
    assert len(d.clips) >= 3  # several clips and transitions were crossed


def test_no_library_bar_is_replayed_within_the_window(lib):
    d = _dance(lib, no_repeat_bars=12, seed=2)
    played = []
    for clip in d.clips:
        bar = clip.library_bar
        for _ in range(clip.bars):
            played.append(bar)
            bar = int(lib.bar_successor[bar])
    for k, bar in enumerate(played):
        assert bar not in played[max(0, k - 12):k]


def test_transitions_are_blended_not_jumps():
    """Arms 0.6 rad apart between the sources: every transition must stay within 1.6x the joint speed the
    motion has without transitions (one source played through)."""
    lib = small_library(arms=(0.0, 0.6, -0.6), genres=("PO", "PO", "PO"), stances=(0.05, 0.05, 0.05))

    def max_speed(d):
        j = d.joints()
        return float((np.linalg.norm(np.diff(j, axis=0), axis=-1) * d.fps).max())

    one = small_library(arms=(0.6,), genres=("PO",), bpms=(100.0,), stances=(0.05,), seconds=40.0)
    own = max_speed(_dance(one, no_repeat_bars=0, max_run_bars=100))
    smooth = _dance(lib, seed=1, no_repeat_bars=24, max_run_bars=1)
    cut = _dance(lib, seed=1, no_repeat_bars=24, max_run_bars=1, blend_s=0.0, plant_feet=False)
    assert len(smooth.transition_frames) >= 5
    assert max_speed(cut) > 5 * own  # a hard cut between these sources jumps (the check can fail)
    assert max_speed(smooth) < 1.6 * own


def test_planted_feet_hold_during_transitions():
    lib = small_library(stances=(0.0, 0.2, -0.1), arms=(0.0, 0.0, 0.0), genres=("PO",) * 3)
    free = _dance(lib, seed=3, max_run_bars=1, no_repeat_bars=24, plant_feet=False)
    held = _dance(lib, seed=3, max_run_bars=1, no_repeat_bars=24)
    assert np.array_equal(free.contacts, held.contacts)

    def slide(d):
        ankles = d.joints()[:, [7, 8]]
        step = np.linalg.norm(np.diff(ankles[..., [0, 2]], axis=0), axis=-1)  # (F-1, 2)
        planted = d.contacts[1:] & d.contacts[:-1]
        return step[planted].max() * d.fps

    assert slide(free) > 0.2  # the stances differ: cross-fading slides the planted feet
    assert slide(held) < 0.05  # held by IK (m/s)


def test_genre_choice_and_errors(lib):
    d = _dance(lib, genre="BR")
    assert {c.genre for c in d.clips} == {"BR"} and d.genre == "BR"
    with pytest.raises(ConfigError, match="no genre 'KR'; it has BR PO"):
        _dance(lib, genre="KR")
    with pytest.raises(ConfigError, match="needs at least 2"):
        library_dance(lib, beat_times=[1.0], duration_s=10.0)
    with pytest.raises(ConfigError, match="needs at least 2"):
        library_dance(lib, beat_times=[], duration_s=10.0)
    with pytest.raises(ConfigError, match="intensity must be a number in"):
        LibraryDancerOptions(intensity=2)
    with pytest.raises(ConfigError, match="duration_s"):
        library_dance(lib, beat_times=BEATS, duration_s=-1)
    with pytest.raises(ConfigError, match="expected a MotionLibrary"):
        library_dance("lib.safetensors", beat_times=BEATS, duration_s=10.0)


def test_intensity_chooses_calmer_or_livelier_bars():
    lib = small_library(arms=(0.0,) * 3, genres=("PO",) * 3)
    calm = _dance(lib, intensity=0.0, seed=0, temperature=0.05)
    lively = _dance(lib, intensity=1.0, seed=0, temperature=0.05)
    rank = lambda d: np.mean([lib.bar_rank[c.library_bar] for c in d.clips])  # noqa: E731
    assert rank(calm) < rank(lively)


def test_covers_songs_with_an_intro_and_an_outro(lib):
    beats = 5.0 + 0.5 * np.arange(20)  # beats only from 5 s to 14.5 s of a 20-s song
    d = library_dance(lib, beat_times=beats, duration_s=20.0, options=LibraryDancerOptions(fps=30.0))
    assert d.n_frames == 600
    speed = np.linalg.norm(np.diff(d.joints(), axis=0), axis=-1).mean(axis=1)
    assert speed[:100].mean() > 1e-3 and speed[-100:].mean() > 1e-3  # it dances through, not frozen
    assert d.clips[0].start_frame == 0 and d.clips[-1].end_frame == 600
    assert BAR_BEATS == 4
