import torch

from ompp.model.piecewise import knots_from_increments, piecewise_linear, piecewise_linear_inverse


def random_map(n, b=4, seed=0):
    g = torch.Generator().manual_seed(seed)
    raw = torch.rand(n, 2 * b + 2, generator=g, dtype=torch.float64)
    return knots_from_increments(raw, b, 1e-3, 2.0)


def test_knots_sorted_and_slopes_positive():
    alpha, beta, kl, kr = random_map(500)
    assert (alpha.diff(dim=1) > 0).all() and (beta.diff(dim=1) > 0).all()
    assert (alpha[:, 1] < 0).all() and (alpha[:, 2] > 0).all()
    assert (kl > 0).all() and (kr > 0).all() and (kl < 2.01).all()


def test_inverse_of_forward_inside_and_far_outside():
    for b in (2, 4, 8):
        params = random_map(4000, b, seed=b)
        z = torch.cat([torch.empty(2000, dtype=torch.float64).uniform_(-3, 3),
                       torch.empty(2000, dtype=torch.float64).uniform_(-100, 100)])
        y = piecewise_linear(z, *params)
        back = piecewise_linear_inverse(y, *params)
        assert (back - z).abs().max() < 1e-5
        # and the other way round
        there = piecewise_linear_inverse(z, *params)
        assert (piecewise_linear(there, *params) - z).abs().max() < 1e-5


def test_inverse_float32():
    params = [p.float() for p in random_map(2000)]
    z = torch.empty(2000).uniform_(-5, 5, generator=torch.Generator().manual_seed(0))
    # float32 rounding, amplified by slopes far from 1: over 300 draws the largest error was
    # 3.1e-5 (about 65 units in the last place at |z| = 5); the unseeded 1e-5 bound was flaky
    err = (piecewise_linear_inverse(piecewise_linear(z, *params), *params) - z).abs().max()
    assert err < 1e-4


def test_monotonic_and_continuous():
    alpha, beta, kl, kr = random_map(1)
    z = torch.linspace(-10, 10, 20001, dtype=torch.float64)
    n = len(z)
    y = piecewise_linear(z, alpha.expand(n, -1), beta.expand(n, -1), kl.expand(n), kr.expand(n))
    assert (y.diff() > 0).all()
    # continuity: no jump bigger than the steepest slope allows
    max_slope = max(float(kl), float(kr), float((beta.diff() / alpha.diff()).max()))
    assert y.diff().max() <= max_slope * float(z[1] - z[0]) * (1 + 1e-6)


def test_knots_map_to_knots():
    alpha, beta, kl, kr = random_map(10)
    for k in range(alpha.shape[1]):
        y = piecewise_linear(alpha[:, k], alpha, beta, kl, kr)
        assert torch.allclose(y, beta[:, k])


def test_identity_at_half():
    raw = torch.full((3, 10), 0.5, dtype=torch.float64)
    params = knots_from_increments(raw, 4, 0.0, 2.0)
    z = torch.linspace(-4, 4, 3, dtype=torch.float64)
    assert torch.allclose(piecewise_linear(z, *params), z)
