from __future__ import annotations

import numpy as np
import pytest
import torch

from choreocam.core.errors import ConfigError
from choreocam.data.representations import (
    EDGE_151,
    EDGE_CONTACT_THRESHOLD,
    ENCHANTDANCE_219,
    decode_edge151,
    decode_enchantdance219,
    encode_edge151,
    encode_enchantdance219,
    foot_contacts,
    matrix_to_rotation_6d_rows,
    project_to_so3,
    rotation_6d_rows_to_matrix,
)
from choreocam.geometry.rotations import axis_angle_to_matrix, rotation_about_axis
from choreocam.geometry.smpl import SMPL_FOOT_JOINTS, Y_UP_TO_Z_UP, smpl_forward_kinematics, y_up_to_z_up


def _motion(rng, frames=12, batch=()):
    return rng.normal(size=(*batch, frames, 24, 3)) * 0.4, rng.normal(size=(*batch, frames, 3))


def _channels(layout, names):
    covered = np.zeros(layout.dim, dtype=int)
    for name in names:
        covered[getattr(layout, name)] += 1
    return covered


def test_layouts_name_every_channel_once():
    assert (_channels(EDGE_151, ("contacts", "root", "rotations")) == 1).all()
    assert (_channels(ENCHANTDANCE_219, ("root", "rotations")) == 1).all()
    assert EDGE_151.contacts == slice(0, 4) and EDGE_151.root == slice(4, 7) and EDGE_151.rotations == slice(7, 151)
    assert EDGE_151.rotation(0) == slice(7, 13) and EDGE_151.rotation(23) == slice(145, 151)
    assert ENCHANTDANCE_219.root == slice(0, 3) and ENCHANTDANCE_219.rotation(1) == slice(12, 21)
    assert EDGE_151.fps == 30 and EDGE_151.up == "z" and ENCHANTDANCE_219.up == "y"
    with pytest.raises(ConfigError, match=r"joint must be an SMPL joint index in \[0, 24\)"):
        EDGE_151.rotation(24)


def test_6d_rows_is_pytorch3d_convention(rng):
    r = axis_angle_to_matrix(rng.normal(size=(5, 3)))
    d6 = matrix_to_rotation_6d_rows(r)
    np.testing.assert_allclose(d6, r[:, :2, :].reshape(5, 6))  # (R00, R01, R02, R10, R11, R12)
    np.testing.assert_allclose(rotation_6d_rows_to_matrix(d6), r, atol=1e-12)
    # Gram–Schmidt on rows: scaled, non-orthogonal rows give the same rotation
    skew = np.concatenate([3.0 * d6[:, :3], d6[:, 3:] + 0.3 * d6[:, :3]], axis=-1)
    np.testing.assert_allclose(rotation_6d_rows_to_matrix(skew), r, atol=1e-12)
    with pytest.raises(ConfigError, match=r"d6 must have shape \(\.\.\., 6\)"):
        rotation_6d_rows_to_matrix(np.zeros((2, 5)))


def test_edge151_known_channels(rng):
    poses, trans = _motion(rng)
    x = encode_edge151(poses, trans)
    assert x.shape == (12, 151)
    np.testing.assert_allclose(x[:, EDGE_151.root], np.stack([trans[:, 0], -trans[:, 2], trans[:, 1]], -1))
    root = Y_UP_TO_Z_UP @ axis_angle_to_matrix(poses[:, 0])
    np.testing.assert_allclose(x[:, EDGE_151.rotation(0)], root[:, :2, :].reshape(12, 6), atol=1e-12)
    np.testing.assert_allclose(x[:, EDGE_151.rotation(5)], axis_angle_to_matrix(poses[:, 5])[:, :2].reshape(12, 6),
                               atol=1e-12)
    # FK of the decoded z-up motion is the y-up FK rotated to z-up
    z = decode_edge151(x, up="z")
    np.testing.assert_allclose(z.joints(), y_up_to_z_up(smpl_forward_kinematics(poses, trans)), atol=1e-12)


def test_edge151_round_trip_and_torch_parity(rng):
    poses, trans = _motion(rng, batch=(2,))
    x = encode_edge151(poses, trans)
    y = decode_edge151(x)
    assert y.up == "y" and y.contacts.shape == (2, 12, 4)
    np.testing.assert_allclose(y.rotations, axis_angle_to_matrix(poses), atol=1e-12)
    np.testing.assert_allclose(y.translation, trans, atol=1e-12)
    np.testing.assert_allclose(axis_angle_to_matrix(y.axis_angle()), axis_angle_to_matrix(poses), atol=1e-10)
    xt = encode_edge151(torch.tensor(poses), torch.tensor(trans))
    assert isinstance(xt, torch.Tensor)
    np.testing.assert_allclose(xt.numpy(), x, atol=1e-12)
    by_matrix = encode_edge151(axis_angle_to_matrix(poses), trans, rotation_format="matrix")
    np.testing.assert_allclose(by_matrix, x, atol=1e-12)
    np.testing.assert_allclose(encode_edge151(poses.reshape(2, 12, 72), trans), x)


def test_gradients_flow_through_decode(rng):
    poses, trans = _motion(rng, frames=4)
    x = torch.tensor(encode_edge151(poses, trans), requires_grad=True)
    decode_edge151(x).joints().sum().backward()
    assert torch.isfinite(x.grad).all() and x.grad[:, EDGE_151.rotations].abs().sum() > 0
    # a network output (not exactly orthogonal): the SVD projection has finite gradients
    noisy = encode_enchantdance219(poses, trans) + rng.normal(scale=0.01, size=(4, 219))
    v = torch.tensor(noisy, requires_grad=True)
    decode_enchantdance219(v).joints().sum().backward()
    assert torch.isfinite(v.grad).all() and v.grad.abs().sum() > 0
    exact = torch.tensor(encode_enchantdance219(poses, trans), requires_grad=True)
    decode_enchantdance219(exact, project=False).joints().sum().backward()
    assert torch.isfinite(exact.grad).all()


def test_contacts_follow_the_threshold():
    frames = 6
    joints = np.zeros((frames, 24, 3))
    slow = EDGE_CONTACT_THRESHOLD * 0.9
    fast = EDGE_CONTACT_THRESHOLD * 1.1
    joints[:, SMPL_FOOT_JOINTS[0], 0] = np.arange(frames) * slow
    joints[:, SMPL_FOOT_JOINTS[1], 1] = np.arange(frames) * fast
    joints[3:, SMPL_FOOT_JOINTS[2], 2] = 1.0  # one jump between frames 2 and 3
    c = foot_contacts(joints)
    assert c.shape == (frames, 4)
    assert c[:, 0].tolist() == [1] * frames
    assert c[:, 1].tolist() == [0] * (frames - 1) + [1]  # the last frame is always in contact
    assert c[:, 2].tolist() == [1, 1, 0, 1, 1, 1]
    assert c[:, 3].tolist() == [1] * frames
    assert foot_contacts(joints[:1]).tolist() == [[1, 1, 1, 1]]
    with pytest.raises(ConfigError, match=r"joints must have shape \(\.\.\., T, 24, 3\)"):
        foot_contacts(np.zeros((3, 22, 3)))


def test_edge151_contacts_of_a_standing_and_a_sliding_body(rng):
    poses = np.zeros((10, 24, 3))
    still = encode_edge151(poses, np.zeros((10, 3)))
    assert (still[:, EDGE_151.contacts] == 1).all()
    slide = np.zeros((10, 3))
    slide[:, 0] = np.arange(10) * 0.05
    moving = encode_edge151(poses, slide)
    assert (moving[:-1, EDGE_151.contacts] == 0).all() and (moving[-1, EDGE_151.contacts] == 1).all()


def test_enchantdance219_round_trip_and_projection(rng):
    poses, trans = _motion(rng, batch=(3,))
    x = encode_enchantdance219(poses, trans)
    assert x.shape == (3, 12, 219)
    np.testing.assert_allclose(x[..., ENCHANTDANCE_219.root], trans)
    np.testing.assert_allclose(x[..., ENCHANTDANCE_219.rotation(2)], axis_angle_to_matrix(poses[..., 2, :]).reshape(
        3, 12, 9))
    back = decode_enchantdance219(x)
    np.testing.assert_allclose(back.rotations, axis_angle_to_matrix(poses), atol=1e-12)
    np.testing.assert_allclose(back.translation, trans)
    assert back.contacts is None and back.up == "y"
    noisy = x + rng.normal(scale=0.02, size=x.shape)
    proj = decode_enchantdance219(noisy).rotations
    np.testing.assert_allclose(proj @ np.swapaxes(proj, -1, -2), np.broadcast_to(np.eye(3), proj.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(proj), 1.0, atol=1e-12)
    assert np.abs(proj - back.rotations).max() < 0.1
    raw = decode_enchantdance219(noisy, project=False).rotations
    np.testing.assert_allclose(raw.reshape(3, 12, 216), noisy[..., 3:])
    xt = encode_enchantdance219(torch.tensor(poses), torch.tensor(trans))
    np.testing.assert_allclose(xt.numpy(), x, atol=1e-12)


def test_project_to_so3_fixes_reflections():
    reflect = np.diag([1.0, 1.0, -1.0])
    out = project_to_so3(reflect @ rotation_about_axis("Z", 0.3))
    np.testing.assert_allclose(np.linalg.det(out), 1.0)
    np.testing.assert_allclose(project_to_so3(rotation_about_axis("Z", 0.3)), rotation_about_axis("Z", 0.3),
                               atol=1e-12)


def test_bad_shapes(rng):
    poses, trans = _motion(rng)
    with pytest.raises(ConfigError, match="they must agree"):
        encode_edge151(poses, trans[:-1])
    with pytest.raises(ConfigError, match=r"axis-angle poses must have shape"):
        encode_enchantdance219(poses[:, :23], trans)
    with pytest.raises(ConfigError, match=r"EDGE 151-d vectors must have shape \(\.\.\., T, 151\)"):
        decode_edge151(np.zeros((3, 150)))
    with pytest.raises(ConfigError, match=r"EnchantDance 219-d vectors must have shape \(\.\.\., T, 219\)"):
        decode_enchantdance219(np.zeros((3, 216)))
    with pytest.raises(ConfigError, match="up must be 'y' or 'z'"):
        decode_edge151(np.zeros((3, 151)), up="x")  # type: ignore[arg-type]
