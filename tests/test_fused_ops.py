"""The fast deformation path computes the reference's function and gradients, with the
compiled kernels and with the torch operations that stand in for them."""


import pytest
import torch

from ompp.config import DeformConfig, GridConfig
from ompp.model.backend import REFERENCE, TORCH, Backend, choose_backend
from ompp.model.bijections import Deformation
from ompp.model.fast import kernels
from ompp.model.fast.fused_ops import grid_rows, piecewise_linear_fused
from ompp.model.grids import lookup_2d
from ompp.model.piecewise import knots_from_increments, piecewise_linear, piecewise_linear_inverse
from tests.test_bijections import perturbed

BACKENDS = {"torch": TORCH}
if kernels.installed():
    BACKENDS.update({"numba-block": Backend(fused=True, compiled=True, block_kernel=True),
                     "numba": Backend(fused=True, compiled=True)})
"""torch operations; the compiled kernels with each coupling block in one pass
(``kernels.block_forward``); the compiled kernels one operation at a time."""


@pytest.fixture(params=list(BACKENDS))
def backend(request) -> Backend:
    """Runs a test once per backend of ``BACKENDS``."""
    return BACKENDS[request.param]


def test_numba_kernels_are_tested_here():
    # the CI install has numba: its kernels must be among the backends checked
    pytest.importorskip("numba")
    assert "numba" in BACKENDS and "numba-block" in BACKENDS


def test_one_choice_of_backend_from_the_config_and_the_device():
    fast = DeformConfig()
    assert choose_backend(DeformConfig(impl="reference")) is REFERENCE
    assert choose_backend(DeformConfig(block="affine")).name == "reference"
    assert choose_backend(DeformConfig(kernels="torch")) is TORCH
    # a GPU never gets the CPU kernels, whatever the config allows
    assert choose_backend(fast, "cuda").name == "fast/torch"
    assert choose_backend(DeformConfig(block_kernel=True), "cuda").name == "fast/torch"
    if kernels.installed():
        assert choose_backend(fast).name == "fast/numba"
        assert choose_backend(DeformConfig(block_kernel=True)).name == "fast/numba-block"
    with pytest.raises(ValueError, match="deform.kernels"):
        choose_backend(DeformConfig(kernels="numba"), "cuda")
    with pytest.raises(ValueError, match="block kernel"):
        Backend(fused=True, block_kernel=True)


def grads(fn, *inputs):
    leaves = [x.detach().clone().requires_grad_() for x in inputs]
    out = fn(*leaves)
    g = torch.randn(out.shape, generator=torch.Generator().manual_seed(7))
    return out.detach(), torch.autograd.grad((out * g).sum(), leaves, allow_unused=True)


@pytest.mark.parametrize("inverse", [False, True])
@pytest.mark.parametrize("n_control", [2, 4, 6])
def test_piecewise_linear_fused_equals_the_reference(backend, inverse, n_control):
    gen = torch.Generator().manual_seed(n_control)
    z = torch.randn(3000, generator=gen) * 2      # inner pieces and both tails
    logits = torch.randn(3000, 2 * n_control + 2, generator=gen)
    ref_map = piecewise_linear_inverse if inverse else piecewise_linear

    def ref(z, lg):
        return ref_map(z, *knots_from_increments(torch.sigmoid(lg), n_control, 1e-3, 2.0))

    def fused(z, lg):
        return piecewise_linear_fused(z, lg, n_control, 1e-3, 2.0, inverse,
                                      compiled=backend.compiled)

    y_ref, g_ref = grads(ref, z, logits)
    y, g = grads(fused, z, logits)
    assert torch.allclose(y, y_ref, atol=1e-5)
    for a, b in zip(g, g_ref):
        assert torch.allclose(a, b, atol=1e-4, rtol=1e-4)


@pytest.mark.parametrize("linear", [None, (0, 1)])
@pytest.mark.parametrize("slope", [None, 0.01])
def test_grid_rows_equals_grid_sample_lookups(backend, linear, slope):
    gen = torch.Generator().manual_seed(1)
    n, c = 2000, 8
    g1 = torch.randn(c, 5, 5, generator=gen)
    g2 = torch.randn(c, 7, 7, generator=gen)
    frames = torch.randn(3, c, generator=gen)
    lin = torch.randn(2, c, generator=gen)
    u = torch.rand(n, generator=gen) * 2 - 1
    v = torch.rand(n, generator=gen) * 2 - 1
    extra = torch.randint(0, 3, (n,), generator=gen)

    def ref(g1, g2, frames, lin, u, v):
        uv = torch.stack([u, v], 1)
        out = lookup_2d(g1, uv) + lookup_2d(g2, uv) + frames[extra]
        if linear is not None:
            out = out + u[:, None] * lin[0] + v[:, None] * lin[1]
        return out if slope is None else torch.nn.functional.leaky_relu(out, slope)

    def fused(g1, g2, frames, lin, u, v):
        table = torch.cat([lin, g1.reshape(c, -1).t(), g2.reshape(c, -1).t(), frames])
        return grid_rows(table, u, v, extra + 2 + 25 + 49, ((5, 2), (7, 27)),
                         linear=linear, slope=slope, compiled=backend.compiled)

    args = (g1, g2, frames, lin, u, v)
    y_ref, g_ref = grads(ref, *args)
    y, g = grads(fused, *args)
    assert torch.allclose(y, y_ref, atol=1e-5)
    for k, (a, b) in enumerate(zip(g, g_ref)):
        if k == 3 and linear is None:
            continue   # the linear rows are unused
        assert torch.allclose(a, b, atol=1e-4, rtol=1e-4), k


SEED = 0
"""torch's global seed for the deformation test's initial parameters. Seeds 0-9 pass but
1: there one of the 2,000 points falls within float32 rounding of a knot, and the
reference and both fast implementations (which agree with each other) differ from it by
2e-3 of the parameter gradient's norm."""


@pytest.mark.parametrize("threads,n", [(1, 2000), (2, 2000), (1, 12)])
def test_fast_deformation_equals_the_reference(backend, threads, n, monkeypatch):
    # 2,000 points project both grid levels (6^2, 12^2 nodes) into the tables; 12 points
    # (24 lookups, under a quarter of 144) project the 6^2 level and read the 12^2 one
    # directly
    torch.set_num_threads(threads)
    monkeypatch.setattr(kernels, "MIN_CHUNK", 256)    # several chunks with two threads
    # the grids' initial values come from torch's global generator: unseeded, every run
    # drew other parameters, and now and then one put a point on a knot
    torch.manual_seed(SEED)
    try:
        grids = GridConfig(spatial_resolutions=(6, 12))
        ref = perturbed(Deformation(9, grids, DeformConfig(impl="reference"), seed=2), 0.05)
        fast = Deformation(9, grids, DeformConfig(impl="fast"), seed=2, backend=backend)
        fast.load_state_dict(ref.state_dict())
        assert fast.fused and not ref.fused
        gen = torch.Generator().manual_seed(3)
        x = torch.randn(n, 3, generator=gen)
        ts, td = (torch.randint(0, 9, (n,), generator=gen) for _ in range(2))
        direct = [len(w.direct) for w in fast._tables(x.device, 2 * n)]
        assert direct == [0 if n == 2000 else 1] * len(direct)
        assert all(len(w.levels) == 2 - d for w, d in zip(fast._tables(x.device, 2 * n), direct))
        # the numba backend runs each block in one pass where every level is in the table
        one_pass = [b._one_pass(w, backend, backend.serves(w.table))
                    for b, w in zip(fast.blocks, fast._tables(x.device, 2 * n))]
        assert one_pass == [backend.block_kernel and n == 2000] * len(one_pass)
        outs = []
        for net in (ref, fast):
            # the reference on one thread: with two, its sums ran in another order from
            # run to run, and now and then a point of 2,000 that close to a knot or a cell
            # border fell on the other side and moved the whole parameter gradient (the
            # test failed about one run in three). The fast path's chunks are summed in a
            # fixed order, so it runs on ``threads`` and stays reproducible.
            torch.set_num_threads(threads if net is fast else 1)
            xx = x.clone().requires_grad_()
            y = net(xx, ts, td)
            (y * torch.sin(y)).sum().backward()
            outs.append((y.detach(), xx.grad, [p.grad for p in net.parameters()]))
            net.zero_grad()
        assert torch.allclose(outs[0][0], outs[1][0], atol=1e-5)
        # input gradients point by point: float32 rounding may still put a point that
        # close to a knot on the other side (7e-4 apart): a point in a thousand may
        # differ, the whole gradient may not
        gx_ref, gx_fast = outs[0][1], outs[1][1]
        off = ((gx_ref - gx_fast).abs() > 1e-4 + 1e-4 * gx_ref.abs()).any(1)
        assert float(off.float().mean()) <= 1e-3
        assert (gx_ref - gx_fast).norm() <= 1e-4 * gx_ref.norm()
        # parameter gradients sum thousands of terms (some nearly cancel): compare the
        # whole gradient relative to its size
        a, b = (torch.cat([p.flatten() for p in o[2]]) for o in outs)
        assert (a - b).norm() <= 1e-4 * a.norm()
        # exact inverse on the fast path, in float32
        u = fast.to_canonical(x, ts)
        assert (u - x).abs().max() > 1e-2
        assert (fast.from_canonical(u, ts) - x).abs().max() < 1e-4
    finally:
        torch.set_num_threads(1)


def test_fast_path_needs_integer_frames_and_cadex_blocks():
    grids = GridConfig(spatial_resolutions=(4, 8))
    fast = perturbed(Deformation(5, grids, DeformConfig(), seed=1), 0.05)
    ref = Deformation(5, grids, DeformConfig(impl="reference"), seed=1)
    ref.load_state_dict(fast.state_dict())
    x = torch.rand(10, 3)
    # fractional frames interpolate the temporal code: the reference computes them, the
    # fast path refuses them instead of rounding them to whole frames
    t = torch.full((10,), 1.5)
    between = ref.to_canonical(x, t)
    assert not torch.equal(between, ref.to_canonical(x, torch.ones(10, dtype=torch.long)))
    with pytest.raises(ValueError, match="whole frames"):
        fast.to_canonical(x, t)
    # whole frames as floats (as a notebook writes torch.zeros(n)) take the fast path
    whole = torch.full((10,), 2)
    assert torch.allclose(fast.to_canonical(x, whole), ref.to_canonical(x, whole), atol=1e-5)
    assert torch.equal(fast.to_canonical(x, whole.float()), fast.to_canonical(x, whole))
    assert not Deformation(5, grids, DeformConfig(block="affine")).fused
    with pytest.raises(ValueError, match="impl"):
        Deformation(5, grids, DeformConfig(impl="gpu"))


@pytest.mark.parametrize("threads", [1, 2])
def test_sample_maps_equals_sample_frames(backend, threads, monkeypatch):
    from ompp.model.fast.sampling_ops import sample_frames, sample_maps
    torch.set_num_threads(threads)
    monkeypatch.setattr(kernels, "MIN_CHUNK", 256)    # several chunks with two threads
    try:
        gen = torch.Generator().manual_seed(5)
        maps = torch.randn(4, 7, 11, generator=gen)
        t = torch.randint(0, 4, (3000,), generator=gen)
        # pixels of a 40 x 25 frame, some beyond its border (clamped: no gradient there)
        xy = torch.rand(3000, 2, generator=gen) * torch.tensor([46.0, 31.0]) - 3.0
        xy[:4] = torch.tensor([[0.0, 0.0], [39.0, 24.0], [39.0, 0.0], [0.0, 24.0]])
        ref, ref_g = grads(lambda m, p: sample_frames(m, t, p, 40, 25), maps, xy)
        out, out_g = grads(lambda m, p: sample_maps(m, t, p, 40, 25, backend.compiled),
                           maps, xy)
        assert torch.allclose(out, ref, atol=1e-5)
        assert torch.allclose(out[:4], maps[t[:4], [0, 6, 0, 6], [0, 10, 10, 0]], atol=1e-5)
        for a, b in zip(ref_g, out_g):
            assert torch.allclose(a, b, atol=1e-4, rtol=1e-4)
        assert bool((out_g[1][(xy[:, 0] < 0) | (xy[:, 0] > 39), 0] == 0).all())
        assert float(out_g[0].abs().sum()) > 0
    finally:
        torch.set_num_threads(1)


def loss_inputs(gen: torch.Generator, n: int = 1500):
    """A (6, 30, 40) depth prior and a batch of ``n`` random correspondences on it, 30%
    of them long-term."""
    from ompp.fit.sampler import Batch
    prior = 1.0 + 0.3 * torch.rand(6, 30, 40, generator=gen)
    t_src, t_dst = (torch.randint(0, 6, (n,), generator=gen) for _ in range(2))
    xy = torch.rand(n, 2, generator=gen) * torch.tensor([39.0, 29.0])
    batch = Batch(t_src, xy, t_dst, xy + torch.randn(n, 2, generator=gen), torch.ones(n),
                  torch.rand(n, generator=gen) < 0.3, torch.ones(n, dtype=torch.bool))
    return prior, batch


def test_fast_loss_terms_equal_the_reference(backend):
    # the whole loss, depth lookups included (the fast path samples the maps in one
    # compiled pass, the reference in four gathers per lookup)
    from ompp.config import preset, with_fields
    from ompp.model.tracker import TrackerModel
    from ompp.fit.objective import loss_terms
    gen = torch.Generator().manual_seed(11)
    prior, batch = loss_inputs(gen)
    out = []
    for impl in ("reference", "fast"):
        cfg = with_fields(preset("tiny"), {"deform.impl": impl})
        model = TrackerModel(prior, cfg, seed=3, backend=backend if impl == "fast" else None)
        assert model.backend.name == (backend.name if impl == "fast" else "reference")
        if out:
            model.load_state_dict(out[0][2])
        else:
            with torch.no_grad():
                model.depth.maps.add_(0.1 * torch.randn(model.depth.maps.shape, generator=gen))
        terms = loss_terms(model, batch, cfg.loss, 10)
        terms.total.backward()
        out.append((terms.as_floats(), model.depth.maps.grad.clone(),
                    model.state_dict()))
    (ref, ref_grad, _), (fast, fast_grad, _) = out
    assert ref.keys() == fast.keys() and "depth_grad" in ref
    for k in ref:
        assert fast[k] == pytest.approx(ref[k], rel=1e-4, abs=1e-6), k
    assert float(ref_grad.abs().sum()) > 0
    assert (fast_grad - ref_grad).norm() <= 1e-4 * ref_grad.norm()


NAN_POSITIONS = """
import torch
from ompp.model.fast.fused_ops import grid_rows
from ompp.model.fast.sampling_ops import sample_maps
n = 200000
for _ in range(5):
  table = torch.randn(30, 8, requires_grad=True)
  u = torch.full((n,), float("nan"), requires_grad=True)
  v = (torch.rand(n) * 2 - 1).requires_grad_()
  out = grid_rows(table, u, v, torch.randint(27, 30, (n,)), ((5, 2),), linear=(0, 1),
                  compiled=True)
  out.sum().backward()
  maps = torch.randn(4, 7, 11, requires_grad=True)
  xy = torch.full((n, 2), float("nan"), requires_grad=True)
  sample_maps(maps, torch.zeros(n, dtype=torch.long), xy, 40, 25, True).sum().backward()
print("ok", bool(torch.isfinite(maps.grad).all()))
"""


def test_nan_positions_through_the_compiled_kernels_leave_memory_whole():
    # a NaN coordinate once became a node index anywhere (int(NaN)): the backward pass
    # wrote through it and the process aborted ("corrupted size vs. prev_size"); a fit
    # now takes the backward pass of a NaN loss before its one read of the step's numbers
    import subprocess
    import sys
    pytest.importorskip("numba")
    r = subprocess.run([sys.executable, "-c", NAN_POSITIONS], capture_output=True, text=True,
                       timeout=300, env={**__import__("os").environ, "OMP_NUM_THREADS": "1"})
    assert r.returncode == 0, r.stderr[-500:]
    assert r.stdout.split()[0] == "ok"
