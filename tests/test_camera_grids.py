import math

import pytest

import torch

from ompp.common.camera import Pinhole, project, scene_bound, unproject
from ompp.config import GridConfig
from ompp.model.depth_maps import DepthMaps
from ompp.model.fast.sampling_ops import sample_frames
from ompp.model.grids import lookup_1d, lookup_2d, temporal_resolutions


def test_project_unproject_round_trip():
    cam = Pinhole(854, 480, 40.0)
    assert math.isclose(cam.focal, 854 / (2 * math.tan(math.radians(20))))
    xy = torch.rand(1000, 2, dtype=torch.float64) * torch.tensor([853.0, 479.0])
    d = torch.rand(1000, dtype=torch.float64) * 10 + 0.1
    back, z = project(unproject(xy, d, cam), cam)
    assert (back - xy).abs().max() < 1e-9 and (z - d).abs().max() < 1e-12


def test_principal_point_projects_to_centre():
    cam = Pinhole(11, 7)
    xy, _ = project(torch.tensor([[0.0, 0.0, 3.0]]), cam)
    assert torch.allclose(xy, torch.tensor([[5.0, 3.0]]))


def test_scene_bound_normalise_round_trip_and_degenerate_axis():
    pts = torch.randn(500, 3)
    pts[:, 2] = 1.0  # constant depth: no extent along z
    b = scene_bound(pts, 0.8)
    assert all(s > 0 for s in b.scale)
    assert torch.allclose(b.denormalise(b.normalise(pts)), pts, atol=1e-5)


def test_temporal_resolutions_never_below_two():
    cfg = GridConfig()
    for t in range(2, 300):
        r = temporal_resolutions(t, cfg)
        assert min(r) >= 2 and max(r) <= max(t, 2)
    assert temporal_resolutions(100, cfg) == [5, 25, 65]


def test_lookup_exact_at_nodes():
    g1 = torch.randn(3, 6)
    s = torch.arange(6) / 5.0
    assert torch.allclose(lookup_1d(g1, s), g1.t(), atol=1e-6)
    g2 = torch.randn(4, 5, 5)
    ii, jj = torch.meshgrid(torch.arange(5), torch.arange(5), indexing="ij")
    uv = torch.stack([jj.flatten(), ii.flatten()], 1) / 4.0 * 2 - 1  # (x, y) of node (row, col)
    assert torch.allclose(lookup_2d(g2, uv), g2[:, ii.flatten(), jj.flatten()].t(), atol=1e-6)


def test_lookup_linear_between_nodes():
    g1 = torch.tensor([[0.0, 10.0]])
    assert torch.allclose(lookup_1d(g1, torch.tensor([0.25])), torch.tensor([[2.5]]))


def test_sample_frames_at_pixel_centres_and_depth_maps():
    maps = torch.rand(3, 7, 9)
    t = torch.tensor([0, 1, 2, 2])
    xy = torch.tensor([[0.0, 0.0], [8.0, 6.0], [3.0, 2.0], [3.5, 2.0]])
    v = sample_frames(maps, t, xy, 9, 7)
    assert torch.allclose(v[:3], torch.stack([maps[0, 0, 0], maps[1, 6, 8], maps[2, 2, 3]]))
    assert torch.allclose(v[3], (maps[2, 2, 3] + maps[2, 2, 4]) / 2)
    prior = torch.full((2, 40, 60), 2.0)
    dm = DepthMaps(prior, 0.3)
    assert dm.maps.shape == (2, 12, 18)
    d = dm.sample(torch.tensor([0, 1]), torch.tensor([[10.3, 20.7], [59.0, 39.0]]))
    assert torch.allclose(d, torch.tensor([2.0, 2.0]))
    assert dm.gradients(torch.tensor([0]), torch.tensor([[5.0, 5.0]])).abs().max() < 1e-6


def test_linear_nearest_depth_maps_as_released():
    prior = torch.arange(1, 2 * 6 * 8 + 1, dtype=torch.float32).reshape(2, 6, 8)
    dm = DepthMaps(prior, 1.0, values="linear", sampling="nearest")
    assert torch.equal(dm.full(), prior) and torch.equal(dm.maps.detach(), prior)
    t = torch.tensor([1, 1, 0])
    xy = torch.tensor([[2.4, 3.4], [2.6, 3.4], [7.2, 5.2]], requires_grad=True)
    d = dm.sample(t, xy)
    assert d.tolist() == [prior[1, 3, 2].item(), prior[1, 3, 3].item(), prior[0, 5, 7].item()]
    d.sum().backward()
    assert xy.grad is None or xy.grad.abs().max() == 0        # no gradient to positions
    assert int((dm.maps.grad != 0).sum()) == 3                 # one map pixel per lookup
    # a linear step of -2 on a depth of 1 reads as the clamp, never as a negative depth
    with torch.no_grad():
        dm.maps[0, 0, 0] = -1.0
    assert dm.sample(torch.tensor([0]), torch.tensor([[0.0, 0.0]])).item() > 0
    # the log maps hold log-depth, and read back the same depth
    log_maps = DepthMaps(prior, 1.0)
    assert torch.allclose(log_maps.maps.exp(), prior) and torch.allclose(log_maps.full(), prior)
    with pytest.raises(ValueError, match="linear"):
        DepthMaps(prior, 1.0, values="inverse")


def test_a_grid_fitted_to_its_own_lookups_is_recovered():
    from ompp.model.grids import fit_grid_1d, fit_grid_2d, lookup_1d, lookup_2d
    g = torch.randn(1, 7)
    s = torch.rand(300)
    assert torch.allclose(fit_grid_1d(s, lookup_1d(g, s)[:, 0], 7), g, atol=1e-4)
    g2 = torch.randn(1, 5, 5)
    uv = torch.rand(800, 2) * 2 - 1
    assert torch.allclose(fit_grid_2d(uv, lookup_2d(g2, uv)[:, 0], 5), g2, atol=1e-4)
    # a finer grid fits a wiggly signal better
    y = torch.sin(20 * s)
    err = [float((lookup_1d(fit_grid_1d(s, y, r), s)[:, 0] - y).abs().mean()) for r in (4, 16)]
    assert err[1] < 0.5 * err[0]


def test_fit_depth_moves_only_the_nodes_near_its_pixels():
    from ompp.model.depth_maps import fit_depth
    prior = torch.ones(2, 40, 60) * 2.0
    dm = DepthMaps(prior, 0.5)
    xy = torch.tensor([[30.0, 20.0]] * 4)
    t = torch.zeros(4, dtype=torch.long)
    losses = fit_depth(dm, t, xy, torch.full((4,), 1.0), steps=30, lr=0.05)
    assert losses[-1] < 0.2 * losses[0]
    moved = (dm.maps.detach() - dm.prior_maps).abs() > 1e-6
    assert moved[0].sum() <= 4 and not moved[1].any()
