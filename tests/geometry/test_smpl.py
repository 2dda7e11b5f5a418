from __future__ import annotations

import numpy as np
import pytest
import torch

from choreocam.core.errors import ConfigError
from choreocam.geometry.rotations import axis_angle_to_matrix, rotation_about_axis
from choreocam.geometry.smpl import (
    SMPL_FOOT_JOINTS,
    SMPL_PARENTS,
    SMPL_PELVIS_REST,
    SMPL_REST_OFFSETS,
    SMPL_REST_POSITIONS,
    Y_UP_TO_Z_UP,
    Z_UP_TO_Y_UP,
    smpl_forward_kinematics,
    smpl_index,
    y_up_to_z_up,
    z_up_to_y_up,
)

#: "derived rest position" column of spec dance.md §2.1 (metres, 5 decimals).
SPEC_REST_POSITIONS = np.array([
    [-0.00217, -0.24079, 0.02858], [0.05641, -0.32307, 0.01092], [-0.06248, -0.33130, 0.01504],
    [0.00227, -0.11639, -0.00980], [0.09986, -0.70954, 0.01896], [-0.10574, -0.71499, 0.01020],
    [0.00675, 0.02157, 0.01702], [0.08507, -1.13641, -0.01847], [-0.08668, -1.13504, -0.02436],
    [0.00449, 0.07760, 0.01987], [0.12612, -1.19670, 0.10357], [-0.12152, -1.19714, 0.10596],
    [-0.00890, 0.28924, -0.01359], [0.07619, 0.19160, 0.00098], [-0.07846, 0.19008, -0.00383],
    [0.00121, 0.37818, 0.03682], [0.19911, 0.23681, -0.01807], [-0.19169, 0.23693, -0.01231],
    [0.45445, 0.22116, -0.04102], [-0.45182, 0.22256, -0.04357], [0.72015, 0.23386, -0.04839],
    [-0.72093, 0.22935, -0.04960], [0.80684, 0.22322, -0.06399], [-0.80968, 0.22070, -0.05971],
])


def test_rest_pose_reproduces_the_spec_table():
    joints = smpl_forward_kinematics(np.zeros((24, 3)), np.zeros(3), add_pelvis_rest=True)
    np.testing.assert_allclose(joints, SPEC_REST_POSITIONS, atol=1e-5)
    np.testing.assert_allclose(SMPL_REST_POSITIONS, SPEC_REST_POSITIONS, atol=1e-5)
    # EDGE's convention: the pelvis sits at the translation, J0 is not added
    t = np.array([1.0, 2.0, -3.0])
    edge = smpl_forward_kinematics(np.zeros(72), t)
    np.testing.assert_allclose(edge, SPEC_REST_POSITIONS - SMPL_PELVIS_REST + t, atol=1e-5)
    np.testing.assert_allclose(edge[0], t, atol=0)


def test_skeleton_constants():
    assert all(p < j for j, p in enumerate(SMPL_PARENTS) if j)
    assert SMPL_REST_OFFSETS.shape == (24, 3) and not SMPL_REST_OFFSETS.flags.writeable
    assert smpl_index("left_ankle", "right_foot") == (7, 11) and SMPL_FOOT_JOINTS == (7, 8, 10, 11)
    with pytest.raises(ConfigError, match="'left_toe' is not an SMPL joint"):
        smpl_index("left_toe")


def test_root_rotation_turns_the_whole_body(rng):
    aa = np.zeros((24, 3))
    aa[0] = [0.0, np.pi / 2, 0.0]
    t = rng.normal(size=3)
    joints = smpl_forward_kinematics(aa, t)
    r = rotation_about_axis("Y", np.pi / 2)
    expected = (SMPL_REST_POSITIONS - SMPL_PELVIS_REST) @ r.T + t
    np.testing.assert_allclose(joints, expected, atol=1e-12)


def test_a_local_rotation_moves_only_the_descendants():
    aa = np.zeros((24, 3))
    aa[18] = [0.0, 0.0, np.pi / 2]  # left elbow, 90° about z
    joints = smpl_forward_kinematics(aa, np.zeros(3))
    rest = SMPL_REST_POSITIONS - SMPL_PELVIS_REST
    rz = rotation_about_axis("Z", np.pi / 2)
    wrist = rest[18] + rz @ SMPL_REST_OFFSETS[20]
    np.testing.assert_allclose(joints[20], wrist, atol=1e-12)
    np.testing.assert_allclose(joints[22], wrist + rz @ SMPL_REST_OFFSETS[22], atol=1e-12)
    unchanged = [j for j in range(24) if j not in (20, 22)]
    np.testing.assert_allclose(joints[unchanged], rest[unchanged], atol=1e-12)


def test_bone_lengths_are_kept_and_formats_agree(rng):
    aa = rng.normal(size=(5, 24, 3))
    t = rng.normal(size=(5, 3))
    joints = smpl_forward_kinematics(aa, t)
    bones = np.linalg.norm(joints[:, 1:] - joints[:, list(SMPL_PARENTS[1:])], axis=-1)
    np.testing.assert_allclose(bones, np.broadcast_to(np.linalg.norm(SMPL_REST_OFFSETS[1:], axis=-1), bones.shape),
                               atol=1e-12)
    flat = smpl_forward_kinematics(aa.reshape(5, 72), t)
    mats = axis_angle_to_matrix(aa)
    by_matrix = smpl_forward_kinematics(mats, t, rotation_format="matrix")
    by_flat_matrix = smpl_forward_kinematics(mats.reshape(5, 216), t, rotation_format="matrix")
    for other in (flat, by_matrix, by_flat_matrix):
        np.testing.assert_allclose(other, joints, atol=1e-12)


def test_scaling_and_broadcasting(rng):
    aa = rng.normal(size=(2, 3, 24, 3))
    t = rng.normal(size=(2, 3, 3))
    np.testing.assert_allclose(smpl_forward_kinematics(aa, t * 90.0, scaling=90.0), smpl_forward_kinematics(aa, t),
                               atol=1e-12)
    one = smpl_forward_kinematics(aa, np.zeros(3))
    assert one.shape == (2, 3, 24, 3)
    np.testing.assert_allclose(one[..., 0, :], 0.0)


def test_custom_offsets(rng):
    off = np.zeros((24, 3))
    off[1:, 1] = 1.0  # every bone one metre up
    joints = smpl_forward_kinematics(np.zeros((24, 3)), np.zeros(3), offsets=off)
    depth = [0] * 24
    for j in range(1, 24):
        depth[j] = depth[SMPL_PARENTS[j]] + 1
    np.testing.assert_allclose(joints[:, 1], depth)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_numpy_torch_parity(rng, dtype):
    aa = rng.normal(size=(4, 24, 3))
    t = rng.normal(size=(4, 3))
    ref = smpl_forward_kinematics(aa, t, add_pelvis_rest=True)
    out = smpl_forward_kinematics(torch.tensor(aa, dtype=dtype), torch.tensor(t, dtype=dtype), add_pelvis_rest=True)
    assert isinstance(out, torch.Tensor) and out.dtype == dtype and out.shape == (4, 24, 3)
    np.testing.assert_allclose(out.numpy(), ref, atol=1e-5 if dtype == torch.float32 else 1e-12)
    mats = torch.tensor(axis_angle_to_matrix(aa), dtype=dtype)
    out_m = smpl_forward_kinematics(mats, torch.tensor(t, dtype=dtype), rotation_format="matrix",
                                    add_pelvis_rest=True)
    np.testing.assert_allclose(out_m.numpy(), ref, atol=1e-5 if dtype == torch.float32 else 1e-12)


def test_gradients(rng):
    aa = torch.tensor(rng.normal(size=(1, 24, 3)) * 0.5, requires_grad=True)
    t = torch.tensor(rng.normal(size=(1, 3)), requires_grad=True)
    assert torch.autograd.gradcheck(lambda a, b: smpl_forward_kinematics(a, b), (aa, t))
    zero = torch.zeros(24, 3, dtype=torch.float64, requires_grad=True)
    smpl_forward_kinematics(zero, torch.zeros(3, dtype=torch.float64)).sum().backward()
    assert torch.isfinite(zero.grad).all()


def test_up_axis_conversions(rng):
    p = rng.normal(size=(7, 3))
    np.testing.assert_allclose(y_up_to_z_up(p), p @ Y_UP_TO_Z_UP.T)
    np.testing.assert_allclose(y_up_to_z_up(np.array([1.0, 2.0, 3.0])), [1.0, -3.0, 2.0])
    np.testing.assert_allclose(z_up_to_y_up(y_up_to_z_up(p)), p)
    np.testing.assert_allclose(Z_UP_TO_Y_UP @ Y_UP_TO_Z_UP, np.eye(3))
    np.testing.assert_allclose(Y_UP_TO_Z_UP, rotation_about_axis("X", np.pi / 2), atol=1e-15)
    assert isinstance(y_up_to_z_up(torch.tensor(p)), torch.Tensor)
    with pytest.raises(ConfigError, match=r"points must have shape \(\.\.\., 3\)"):
        y_up_to_z_up(np.zeros((2, 4)))


def test_bad_inputs():
    with pytest.raises(ConfigError, match=r"axis-angle rotations must have shape \(\.\.\., 24, 3\) or \(\.\.\., 72\)"):
        smpl_forward_kinematics(np.zeros((5, 23, 3)), np.zeros((5, 3)))
    with pytest.raises(ConfigError, match=r"rotation matrices must have shape"):
        smpl_forward_kinematics(np.zeros((5, 24, 3)), np.zeros((5, 3)), rotation_format="matrix")
    with pytest.raises(ConfigError, match="rotation_format must be 'axis_angle' or 'matrix'"):
        smpl_forward_kinematics(np.zeros((24, 3)), np.zeros(3), rotation_format="quat")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"translation must have shape \(\.\.\., 3\)"):
        smpl_forward_kinematics(np.zeros((24, 3)), np.zeros(2))
    with pytest.raises(ConfigError, match="does not broadcast"):
        smpl_forward_kinematics(np.zeros((5, 24, 3)), np.zeros((4, 3)))
    with pytest.raises(ConfigError, match="scaling must be a positive finite number"):
        smpl_forward_kinematics(np.zeros((24, 3)), np.zeros(3), scaling=0.0)
    with pytest.raises(ConfigError, match=r"offsets must have shape \(24, 3\)"):
        smpl_forward_kinematics(np.zeros((24, 3)), np.zeros(3), offsets=np.zeros((23, 3)))
    with pytest.raises(ConfigError, match="one library"):
        smpl_forward_kinematics(torch.zeros(24, 3), np.zeros(3))
