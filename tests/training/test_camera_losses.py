"""Tests of the DanceCamera3D losses (spec dancecamera3d.md §6)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from choreocam.core.errors import ConfigError, FormatError
from choreocam.data.dcm import DcmNormalizers
from choreocam.data.normalize import MinMaxNormalizer
from choreocam.geometry.camera import camera_rotation_matrix, joint_visibility, mmd_camera_pose
from choreocam.training.camera_losses import (
    CameraLoss,
    CameraLossConfig,
    body_attention_terms,
    decode_camera,
    motion_terms,
)
from choreocam.training.tasks import LossOutput

J, N = 60, 12


def _normalizers() -> DcmNormalizers:
    """Ranges wide enough that every value of these tests lies inside (no clipping)."""
    return DcmNormalizers(
        pose=MinMaxNormalizer(np.full(3 * J, -40.0), np.full(3 * J, 40.0)),
        distance=MinMaxNormalizer([-80.0], [80.0]),
        position=MinMaxNormalizer([-40.0, -40.0, -40.0], [40.0, 40.0, 40.0]),
        rotation=MinMaxNormalizer([-3.2, -3.2, -3.2], [3.2, 3.2, 3.2]),
        fov=MinMaxNormalizer([5.0], [120.0]),
        eye=MinMaxNormalizer([-80.0, -80.0, -80.0], [80.0, 80.0, 80.0]),
    )


def _scene(b: int = 2) -> tuple[torch.Tensor, torch.Tensor]:
    """Raw polar cameras (b, N, 8) looking at a dancer and raw joints (b, N, J, 3) around (0, 10, 0)."""
    g = torch.Generator().manual_seed(0)
    joints = torch.randn(b, N, J, 3, generator=g) * torch.tensor([3.0, 4.0, 3.0]) + torch.tensor([0.0, 10.0, 0.0])
    cam = torch.zeros(b, N, 8)
    cam[..., 0] = -30.0  # distance (|d| in the dcm convention): eye 30 units from the interest point
    cam[..., 2] = 10.0  # interest point y
    cam[..., 5] = torch.linspace(-0.2, 0.2, N)  # ry: a slow pan
    cam[..., 7] = 30.0  # fov (degrees)
    return cam, joints


def _loss(config: CameraLossConfig | None = None) -> CameraLoss:
    return CameraLoss.from_normalizers(config or CameraLossConfig(), _normalizers())


def _norm_inputs(loss: CameraLoss, cam: torch.Tensor, joints: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    cam_n = cam * loss.camera_scale + loss.camera_offset
    pose_n = joints.flatten(-2) * loss.pose_scale + loss.pose_offset
    return cam_n, pose_n


def _gt_mask(cam: torch.Tensor, joints: torch.Tensor) -> torch.Tensor:
    pose = mmd_camera_pose(cam[..., 0], cam[..., 1:4], cam[..., 4:7], convention="dcm")
    return joint_visibility(joints, pose, cam[..., 7]).float()


def test_zero_for_a_perfect_prediction() -> None:
    loss = _loss()
    cam, joints = _scene()
    mask = _gt_mask(cam, joints)
    assert 0 < mask.mean() < 1  # some joints are out of view, so the mask matters
    cam_n, pose_n = _norm_inputs(loss, cam, joints)
    out = loss(cam_n, cam_n.clone(), pose=pose_n, mask=mask)
    assert isinstance(out, LossOutput)
    assert set(out.terms) == {"reconstruction", "velocity", "acceleration", "body_attention", "body_outside"}
    for name in ("reconstruction", "velocity", "acceleration", "body_attention"):
        assert out.terms[name] == 0, name
    assert out.total == 0
    assert out.metrics["visible_kept"] == 1


def test_velocity_and_acceleration_known_answers() -> None:
    target = torch.zeros(1, 10, 8)
    n = torch.arange(10.0)
    ramp = target.clone()
    ramp[0, :, 0] = 0.1 * n  # error a·n in one of 8 channels
    rec, vel, acc = motion_terms(ramp, target)
    torch.testing.assert_close(rec, (0.01 * n.square()).sum() / 80)
    torch.testing.assert_close(vel, torch.tensor(0.01 / 8))
    torch.testing.assert_close(acc, torch.tensor(0.0))
    quad = target.clone()
    quad[0, :, 3] = 0.1 * n.square()  # Δ = a(2n + 1), Δ² = 2a
    _, vel, acc = motion_terms(quad, target)
    torch.testing.assert_close(vel, (0.1 * (2 * torch.arange(9.0) + 1)).square().sum() / (9 * 8))
    torch.testing.assert_close(acc, torch.tensor(0.04 / 8))
    # a constant offset only costs reconstruction
    rec, vel, acc = motion_terms(target + 0.5, target)
    assert rec == 0.25 and vel == 0 and acc == 0
    with pytest.raises(ConfigError, match="frames >= 3"):
        motion_terms(torch.zeros(1, 2, 8), torch.zeros(1, 2, 8))


def test_weights_combine_the_terms() -> None:
    cfg = CameraLossConfig(reconstruction_weight=1.0, velocity_weight=0.0, acceleration_weight=0.0,
                           body_attention_weight=0.0)
    loss = _loss(cfg)
    cam, joints = _scene()
    cam_n, pose_n = _norm_inputs(loss, cam, joints)
    pred = cam_n + 0.1
    out = loss(pred, cam_n, pose=pose_n, mask=_gt_mask(cam, joints))
    torch.testing.assert_close(out.total, out.terms["reconstruction"])
    full = _loss()(pred, cam_n, pose=pose_n, mask=_gt_mask(cam, joints))
    t = full.terms
    want = 2 * t["reconstruction"] + 5 * t["velocity"] + 5 * t["acceleration"] + 0.0015 * t["body_attention"]
    torch.testing.assert_close(full.total, want)


def test_hinge_zero_iff_gt_visible_joints_stay_visible() -> None:
    loss = _loss()
    cam, joints = _scene()
    mask = _gt_mask(cam, joints)
    _, pose_n = _norm_inputs(loss, cam, joints)
    # a wider view sees everything the GT camera sees: no penalty, although the camera differs
    wide = cam.clone()
    wide[..., 7] = 60.0
    wide_n, _ = _norm_inputs(loss, wide, joints)
    out = loss(wide_n, _norm_inputs(loss, cam, joints)[0], pose=pose_n, mask=mask)
    assert out.terms["body_attention"] == 0 and out.terms["reconstruction"] > 0
    # looking away loses GT-visible joints: positive hinge
    away = cam.clone()
    away[..., 5] += 0.8
    away_n, _ = _norm_inputs(loss, away, joints)
    out = loss(away_n, _norm_inputs(loss, cam, joints)[0], pose=pose_n, mask=mask)
    assert out.terms["body_attention"] > 0
    assert out.metrics["visible_kept"] < 1
    # only GT-visible joints count: with an empty mask looking away is free
    out = loss(away_n, _norm_inputs(loss, cam, joints)[0], pose=pose_n, mask=torch.zeros_like(mask))
    assert out.terms["body_attention"] == 0


def test_hinge_agrees_with_the_visibility_rule_per_joint() -> None:
    cam, joints = _scene(1)
    cam[..., 5] += 0.3
    pose = mmd_camera_pose(cam[..., 0], cam[..., 1:4], cam[..., 4:7], convention="dcm")
    visible = joint_visibility(joints, pose, cam[..., 7])
    for j in range(0, J, 7):
        one = torch.zeros(1, N, J)
        one[..., j] = 1.0
        inside, _ = body_attention_terms(joints, pose, cam[..., 7], one)
        assert (inside > 0) == (not bool(visible[..., j].all())), j


def test_outside_term() -> None:
    cfg = CameraLossConfig(body_outside_weight=1.0)
    loss = _loss(cfg)
    cam, joints = _scene()
    mask = _gt_mask(cam, joints)
    cam_n, pose_n = _norm_inputs(loss, cam, joints)
    assert loss(cam_n, cam_n, pose=pose_n, mask=mask).terms["body_outside"] == 0  # invisible joints are outside
    out = loss(cam_n, cam_n, pose=pose_n, mask=torch.zeros_like(mask))  # claim all invisible: visible ones cost
    assert out.terms["body_outside"] > 0 and out.total == out.terms["body_outside"]
    assert _loss()(cam_n, cam_n, pose=pose_n, mask=torch.zeros_like(mask)).total == 0  # weight 0 by default


def test_gradients_are_finite_and_reach_the_prediction() -> None:
    loss = _loss()
    cam, joints = _scene()
    cam_n, pose_n = _norm_inputs(loss, cam, joints)
    g = torch.Generator().manual_seed(2)
    pred = (cam_n + 0.3 * torch.randn(cam_n.shape, generator=g)).clamp(-0.99, 0.99).requires_grad_(True)
    out = loss(pred, cam_n, pose=pose_n, mask=_gt_mask(cam, joints))
    out.total.backward()
    assert torch.isfinite(pred.grad).all() and pred.grad.abs().sum() > 0
    # the hinge alone sends a gradient to the camera channels
    pred.grad = None
    out = loss(pred, cam_n, pose=pose_n, mask=_gt_mask(cam, joints))
    out.terms["body_attention"].backward()
    assert out.terms["body_attention"] > 0
    assert torch.isfinite(pred.grad).all()
    assert all(pred.grad[..., c].abs().sum() > 0 for c in range(8))  # distance, target, rotation and fov
    # a joint exactly at the eye (zero-length vectors) stays finite
    pose = mmd_camera_pose(torch.zeros(1), torch.zeros(1, 3), torch.zeros(1, 3, requires_grad=True), convention="dcm")
    fov = torch.full((1,), 30.0, requires_grad=True)
    inside, _ = body_attention_terms(torch.zeros(1, 1, 3), pose, fov, torch.ones(1, 1))
    inside.backward()
    assert torch.isfinite(fov.grad).all()


def test_decode_polar_matches_geometry_and_centric_agrees() -> None:
    g = torch.Generator().manual_seed(4)
    cam = torch.randn(5, 8, generator=g, dtype=torch.float64)
    cam[:, 0] *= 20
    cam[:, 7] = 35.0
    pose, fov = decode_camera(cam)
    ref = mmd_camera_pose(cam[:, 0].numpy(), cam[:, 1:4].numpy(), cam[:, 4:7].numpy(), convention="dcm")
    for a, b in ((pose.eye, ref.eye), (pose.x_axis, ref.x_axis), (pose.y_axis, ref.y_axis), (pose.z_axis, ref.z_axis)):
        np.testing.assert_allclose(a.numpy(), b, atol=1e-12)
    assert torch.equal(fov, cam[:, 7])
    # spec §3.2: the eye sits |d| from the (z-flipped) interest point, looking at it
    target_rh = cam[:, 1:4] * torch.tensor([1.0, 1.0, -1.0], dtype=torch.float64)
    torch.testing.assert_close(pose.eye + cam[:, :1].abs() * pose.z_axis, target_rh)
    # centric [rx, ry, rz, fov, ex, ey, ez] of the same camera decodes to the same pose
    centric = torch.cat([cam[:, 4:8], pose.eye], dim=-1)
    cpose, cfov = decode_camera(centric, camera_format="centric")
    for a, b in ((cpose.eye, pose.eye), (cpose.x_axis, pose.x_axis), (cpose.z_axis, pose.z_axis)):
        torch.testing.assert_close(a, b)
    torch.testing.assert_close(cpose.y_axis, camera_rotation_matrix(cam[:, 4:7], convention="dcm")[..., :, 1])
    assert torch.equal(cfov, cam[:, 7])
    with pytest.raises(ConfigError, match=r"\(\.\.\., 7\) tensor for the centric camera"):
        decode_camera(cam, camera_format="centric")


def test_centric_loss_uses_rotation_fov_eye_normalisers() -> None:
    norms = _normalizers()
    loss = CameraLoss.from_normalizers(CameraLossConfig(camera_format="centric"), norms)
    want = np.concatenate([norms.rotation.scale, norms.fov.scale, norms.eye.scale])
    np.testing.assert_allclose(loss.camera_scale.numpy(), want)
    cam, joints = _scene()
    pose = mmd_camera_pose(cam[..., 0], cam[..., 1:4], cam[..., 4:7], convention="dcm")
    centric = torch.cat([cam[..., 4:8], pose.eye], dim=-1)
    cam_n = centric * loss.camera_scale + loss.camera_offset
    pose_n = joints.flatten(-2) * loss.pose_scale + loss.pose_offset
    out = loss(cam_n, cam_n, pose=pose_n, mask=_gt_mask(cam, joints))
    assert out.total < 1e-6 and out.metrics["visible_kept"] == 1


def test_config_round_trip_and_bad_values() -> None:
    cfg = CameraLossConfig(body_attention_weight=0.0, camera_format="centric")
    assert CameraLossConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg
    d = CameraLossConfig()
    assert (d.reconstruction_weight, d.velocity_weight, d.acceleration_weight, d.body_attention_weight,
            d.body_outside_weight) == (2.0, 5.0, 5.0, 0.0015, 0.0)
    with pytest.raises(ConfigError, match="velocity_weight must be a finite number >= 0"):
        CameraLossConfig(velocity_weight=-1.0)
    with pytest.raises(ConfigError, match="camera_format"):
        CameraLossConfig(camera_format="euler")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="clip_denormalization"):
        CameraLossConfig(clip_denormalization=1)  # type: ignore[arg-type]
    with pytest.raises(FormatError, match="unknown CameraLossConfig fields"):
        CameraLossConfig.from_dict({"gain": 1})


def test_bad_inputs_raise() -> None:
    loss = _loss()
    cam, joints = _scene()
    cam_n, pose_n = _norm_inputs(loss, cam, joints)
    mask = _gt_mask(cam, joints)
    with pytest.raises(ConfigError, match="target must have the shape"):
        loss(cam_n, cam_n[:, :5], pose=pose_n, mask=mask)
    with pytest.raises(ConfigError, match=r"pose must be \(2, 12, 180\)"):
        loss(cam_n, cam_n, pose=pose_n[..., :90], mask=mask)
    with pytest.raises(ConfigError, match=r"mask must be \(2, 12, 60\)"):
        loss(cam_n, cam_n, pose=pose_n, mask=mask[..., :10])
    with pytest.raises(ConfigError, match="polar camera"):
        loss(cam_n[..., :7], cam_n[..., :7], pose=pose_n, mask=mask)
    with pytest.raises(ConfigError, match="3·J channels"):
        CameraLoss(CameraLossConfig(), camera_scale=np.ones(8), camera_offset=np.zeros(8), pose_scale=np.ones(10),
                   pose_offset=np.zeros(10))
    with pytest.raises(ConfigError, match="camera_scale must have 8 channels"):
        CameraLoss(CameraLossConfig(), camera_scale=np.ones(7), camera_offset=np.zeros(8), pose_scale=np.ones(9),
                   pose_offset=np.zeros(9))
