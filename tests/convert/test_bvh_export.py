from __future__ import annotations

import numpy as np
import pytest

from choreocam.convert.bvh_export import baked_to_bvh, bvh_joint_positions
from choreocam.convert.mannequin import build_mannequin
from choreocam.convert.mmd_playback import bake_motion
from choreocam.core.errors import ConfigError
from choreocam.formats.bvh import bvh_to_text, parse_bvh
from choreocam.formats.vmd import read_vmd
from tests.conftest import sample_file
from tests.fixtures.render_builders import dance_vmd


def _check(model, motion, *, scale=1.0):
    baked = bake_motion(model, motion)
    bvh = baked_to_bvh(baked.world, model, fps=baked.fps, scale=scale)
    back = parse_bvh(bvh_to_text(bvh, precision=6))
    pos = bvh_joint_positions(back)
    index = {j.name: k for k, j in enumerate(back.joints)}
    names = [n.replace(" ", "_") for n in baked.bone_names]
    order = [index[n] for n in names]
    return baked, back, pos[:, order] / scale


def test_export_replays_the_baked_motion(tmp_path):
    model = build_mannequin()
    baked, bvh, pos = _check(model, read_vmd(dance_vmd(tmp_path / "d.vmd", frames=60)), scale=0.08)
    np.testing.assert_allclose(pos, baked.positions, atol=1e-3)
    assert bvh.n_frames == baked.n_frames and bvh.fps == pytest.approx(30.0)
    assert bvh.joints[0].parent == -1 and all(j.parent < k for k, j in enumerate(bvh.joints))
    moving = {j.name for j in bvh.joints if "Xposition" in j.channels}
    assert "センター" in moving and "左腕" not in moving


def test_export_of_the_real_dance():
    model_path = sample_file("mmd", "models", "default", "miku_v2.pmd")
    from choreocam.formats.model import read_model

    vmd = read_vmd(sample_file("mmd", "wavefile", "wavefile_v2.vmd"))
    vmd.bones = vmd.bones[vmd.bones["frame"] <= 300]
    baked, _, pos = _check(read_model(model_path), vmd)
    np.testing.assert_allclose(pos, baked.positions, atol=2e-3)


def test_bad_input():
    model = build_mannequin()
    with pytest.raises(ConfigError, match=r"world matrices must have shape \(frames, 78, 4, 4\)"):
        baked_to_bvh(np.zeros((3, 5, 4, 4)), model, fps=30)
    with pytest.raises(ConfigError, match="fps and scale must be positive"):
        baked_to_bvh(np.tile(np.eye(4), (1, 78, 1, 1)), model, fps=0)
