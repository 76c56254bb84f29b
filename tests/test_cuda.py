"""The CPU oracles again on a CUDA GPU (issue 43): the fast path against the CPU reference,
the loss, the batch transfer and the step's waits for the device. Skipped where no GPU is
usable (this project's development machine); run them when one is lent:
``python -m pytest -q tests/test_cuda.py``."""

import warnings

import pytest
import torch

pytestmark = pytest.mark.skipif(not torch.cuda.is_available(),
                                reason="no CUDA GPU here: these run when a GPU is lent")

SEED = 5


def test_fast_deformation_on_the_gpu_equals_the_cpu_reference():
    from ompp.config import DeformConfig, GridConfig
    from ompp.model.bijections import Deformation
    from tests.test_bijections import perturbed
    torch.manual_seed(SEED)
    grids = GridConfig(spatial_resolutions=(6, 12))
    ref = perturbed(Deformation(9, grids, DeformConfig(impl="reference"), seed=2), 0.05)
    fast = Deformation(9, grids, DeformConfig(impl="fast"), seed=2)
    fast.load_state_dict(ref.state_dict())
    fast = fast.cuda()
    gen = torch.Generator().manual_seed(3)
    x = torch.randn(2000, 3, generator=gen)
    ts, td = (torch.randint(0, 9, (2000,), generator=gen) for _ in range(2))
    xr = x.clone().requires_grad_()
    xf = x.cuda().requires_grad_()
    yr = ref(xr, ts, td)
    yf = fast(xf, ts.cuda(), td.cuda())
    assert torch.allclose(yf.cpu(), yr, atol=1e-4)
    g = torch.randn(yr.shape, generator=gen)
    (yr * g).sum().backward()
    (yf * g.cuda()).sum().backward()
    # float rounding may put a point that close to a knot on the other side: a point in a
    # thousand may differ, as on the CPU (tests/test_fused_ops.py)
    off = ((xf.grad.cpu() - xr.grad).abs() > 1e-3 + 1e-3 * xr.grad.abs()).any(1)
    assert off.float().mean() <= 2e-3


def test_loss_terms_on_the_gpu_equal_the_cpu_ones():
    from ompp.config import preset
    from ompp.fit.objective import loss_terms
    from ompp.model.tracker import TrackerModel
    from tests.test_fused_ops import loss_inputs
    prior, batch = loss_inputs(torch.Generator().manual_seed(11))
    cfg = preset("tiny")
    cpu = TrackerModel(prior, cfg, seed=3)
    gpu = TrackerModel(prior, cfg, seed=3).cuda()
    gpu.load_state_dict(cpu.state_dict())
    a = loss_terms(cpu, batch, cfg.loss, 10).as_floats()
    b = loss_terms(gpu, batch.to("cuda"), cfg.loss, 10).as_floats()
    assert a.keys() == b.keys()
    for k in a:
        assert b[k] == pytest.approx(a[k], rel=1e-4, abs=1e-6), k


def test_a_batch_reaches_the_gpu_whole_from_pinned_memory():
    from ompp.fit.sampler import Batch
    n = 100
    gen = torch.Generator().manual_seed(1)
    b = Batch(torch.randint(0, 5, (n,), generator=gen), torch.rand(n, 2, generator=gen),
              torch.randint(0, 5, (n,), generator=gen), torch.rand(n, 2, generator=gen),
              torch.ones(n), torch.rand(n, generator=gen) < 0.5,
              torch.ones(n, dtype=torch.bool), counts=(60, 40, 0))
    g = b.to("cuda")
    torch.cuda.synchronize()
    assert g.counts == b.counts and g.t_src.is_cuda
    for f in Batch.TENSORS:
        if getattr(b, f) is not None:
            assert torch.equal(getattr(g, f).cpu(), getattr(b, f)), f


def waits_in_a_fit(scene, cfg, steps: int) -> int:
    from ompp.common.options import RunOptions
    from ompp.config import with_fields
    from ompp.fit.training import fit
    cfg = with_fields(cfg, {"train.iterations": steps, "train.checkpoint_every": 0,
                            "train.checkpoint_seconds": 0.0})
    torch.cuda.set_sync_debug_mode("warn")
    try:
        with warnings.catch_warnings(record=True) as seen:
            warnings.simplefilter("always")
            fit(scene, cfg, None, RunOptions(log=lambda m: None, device="cuda"))
    finally:
        torch.cuda.set_sync_debug_mode("default")
    return sum("synchronizing" in str(w.message) for w in seen)


def test_a_step_on_the_gpu_waits_for_the_device_twice(small_scene, small_cfg):
    # the loss terms before the backward pass and the gradient norms before the update,
    # each read in one copy (benchmarks/speed/step_syncs.py counts the same on the CPU)
    extra = 10
    per_step = (waits_in_a_fit(small_scene, small_cfg, 10 + extra)
                - waits_in_a_fit(small_scene, small_cfg, 10)) / extra
    assert per_step <= 2, per_step
