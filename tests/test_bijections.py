import pytest
import torch

from ompp.config import DeformConfig, GridConfig
from ompp.model.bijections import Deformation, coupling_masks


def perturbed(net: Deformation, scale: float = 0.2, seed: int = 0) -> Deformation:
    """Random parameters far from the near-identity initialisation (at 0.2 points move by
    hundreds of units; much larger makes the stack numerically ill-conditioned)."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in net.parameters():
            p.add_(torch.randn(p.shape, generator=g) * scale)
    return net


@pytest.mark.parametrize("block", ["cadex++", "affine"])
def test_inverse_of_forward(block):
    grids = GridConfig(spatial_resolutions=(4, 8))
    net = perturbed(Deformation(7, grids, DeformConfig(block=block), seed=1).double())
    x = torch.randn(3000, 3, dtype=torch.float64) * 2
    x[:500] *= 50  # far outside the control-point range
    t = torch.randint(0, 7, (3000,))
    u = net.to_canonical(x, t)
    assert (net.from_canonical(u, t) - x).abs().max() < 1e-5
    assert (u - x).abs().max() > 1e-2  # the map is not the identity
    t2 = torch.randint(0, 7, (3000,))
    y = net(x, t, t2)
    assert (net(y, t2, t) - x).abs().max() < 1e-5


def test_every_coordinate_changed_twice():
    masks = coupling_masks(6, torch.Generator().manual_seed(5))
    assert sorted(masks) == [0, 0, 1, 1, 2, 2]


@pytest.mark.parametrize("block", ["cadex++", "affine"])
def test_gradients_reach_every_parameter(block):
    net = perturbed(Deformation(5, GridConfig(spatial_resolutions=(4, 8)),
                                DeformConfig(block=block)), 0.1)
    x = torch.rand(4000, 3) * 2 - 1
    t = torch.randint(0, 5, (4000,))
    net(x, t, (t + 1) % 5).square().sum().backward()
    for name, p in net.named_parameters():
        assert p.grad is not None and p.grad.abs().sum() > 0, name


def test_fresh_network_is_near_identity():
    net = Deformation(10, GridConfig(), DeformConfig())
    x = torch.rand(100, 3) * 2 - 1
    assert (net.to_canonical(x, torch.zeros(100, dtype=torch.long)) - x).abs().max() < 0.05
