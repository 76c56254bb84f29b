import pytest
import torch

from ompp.config import LossConfig
from ompp.fit.losses import (depth_gradient_l2, hard_weights, inlier_mask, longterm_weight,
    pixel_l1,
                         weighted_mean)


def test_pixel_l1_and_gradient_l2():
    assert pixel_l1(torch.tensor([[1.0, 2.0]]), torch.tensor([[4.0, -2.0]])).item() == 7.0
    assert depth_gradient_l2(torch.tensor([[3.0, 4.0]]), torch.zeros(1, 2)).item() == 5.0
    assert weighted_mean(torch.tensor([1.0, 3.0]), torch.tensor([1.0, 3.0])).item() == 2.5


def test_longterm_schedule_and_outliers():
    cfg = LossConfig()
    assert [longterm_weight(s, cfg) for s in (0, 999, 1000, 2500)] == [1.0, 1.0, 0.1, 0.01]
    err = torch.tensor([1.0, 1.0, 1.0, 5.0, 9.0])
    lt = torch.tensor([True, True, True, True, False])
    assert inlier_mask(err, lt, 10, cfg).all()  # before the outlier step nothing is dropped
    keep = inlier_mask(err, lt, 2000, cfg)
    assert keep.tolist() == [True, True, True, False, True]  # flow pairs are never dropped


def test_hard_weights():
    err = torch.tensor([0.0, 1.0, 2.0, 2.0, 100.0])
    w = hard_weights(err, 10.0)
    assert w.tolist() == pytest.approx([0.1, 0.5, 1.0, 1.0, 10.0])
    assert hard_weights(err, 0.0).tolist() == [1.0] * 5


def test_a_point_behind_the_camera_has_a_bounded_loss_and_gradient():
    from ompp.common.camera import Pinhole, unproject
    from ompp.fit.losses import outlier_l1, project_for_loss
    cam = Pinhole(160, 120)
    g = torch.Generator().manual_seed(0)
    xy_dst = 2 + torch.rand(4096, 2, generator=g) * torch.tensor([155.0, 115.0])
    d_dst = 1.0 + torch.rand(4096, generator=g)
    pts = unproject(xy_dst, d_dst, cam) + 0.001 * torch.randn(4096, 3, generator=g)
    pts[0, 2] = -0.05                    # behind the camera
    pts[1, 0] = 50.0                     # far off the frame, in front of the camera
    pts.requires_grad_(True)

    def total(cfg):
        xy, z, valid, z_ok = project_for_loss(pts, cam, cfg)
        err = torch.where(valid, pixel_l1(xy, xy_dst), 0.0)
        loss = weighted_mean(err, valid.float())
        if cfg.mask_invalid:
            loss = loss + (outlier_l1(pts, xy_dst, d_dst, cam) * (~valid).float()).mean()
        return loss, valid

    loss, valid = total(LossConfig())
    assert valid.tolist()[:3] == [False, False, True] and int((~valid).sum()) == 2
    grad, = torch.autograd.grad(loss, pts)
    assert torch.isfinite(loss) and loss.item() < 10.0
    # the pull-back on the hidden point is at most focal / depth per unit of the batch mean
    assert torch.isfinite(grad).all() and grad.abs().max().item() < cam.focal
    assert grad[0].abs().sum() > 0 and grad[1].abs().sum() > 0   # both are pulled back
    # without the mask the one point behind the camera swamps the batch
    bad, _ = total(LossConfig(mask_invalid=False))
    assert bad.item() > 1e4


def test_flow_and_longterm_terms_are_averaged_apart():
    from ompp.fit.losses import split_mean
    lt_few = torch.tensor([False] * 8 + [True] * 2)
    lt_many = torch.tensor([False] * 2 + [True] * 8)
    values = lambda lt: torch.where(lt, 10.0, 1.0)   # flow error 1, long-term error 10
    w = torch.ones(10)
    # separate means: 1 + 0.5 x 10 whatever the counts
    for lt in (lt_few, lt_many):
        assert split_mean(values(lt), w, lt, 0.5, True).item() == pytest.approx(6.0)
    # pooled: the long-term share follows its count
    assert split_mean(values(lt_few), w, lt_few, 0.5, False).item() == pytest.approx(18 / 9)
    assert split_mean(values(lt_many), w, lt_many, 0.5, False).item() == pytest.approx(42 / 6)
    # no long-term correspondence: the flow mean alone
    none = torch.zeros(10, dtype=torch.bool)
    assert split_mean(torch.full((10,), 3.0), w, none, 0.5, True).item() == pytest.approx(3.0)


def test_long_gap_flow_outliers_are_dropped_by_hand():
    from types import SimpleNamespace
    from ompp.fit.strategies import FarFlowOutliers
    strategy = FarFlowOutliers(factor=2.0, min_gap=2, start_step=10)
    err = torch.tensor([1.0, 1.0, 1.0, 5.0, 5.0, 5.0])
    flow = torch.tensor([True, True, True, True, True, False])
    batch = SimpleNamespace(flow=flow, t_src=torch.zeros(6, dtype=torch.long),
                            t_dst=torch.tensor([1, 2, 3, 1, 2, 3]))
    valid = torch.ones(6, dtype=torch.bool)
    w = torch.full((6,), 0.5)
    # the flow rows' median error is 1: only the 2-frame row at 5 px goes; the 1-frame row
    # at 5 px is below the smallest gap, and the last row is not flow
    assert strategy.reweight(err, batch, valid, 20, w).tolist() == [0.5] * 4 + [0.0, 0.5]
    assert strategy.reweight(err, batch, valid, 5, w).tolist() == [0.5] * 6   # before the step
