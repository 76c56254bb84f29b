import pytest
import torch

from ompp.config import LossConfig
from ompp.losses import (depth_gradient_l2, hard_weights, inlier_mask, longterm_weight, pixel_l1,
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
