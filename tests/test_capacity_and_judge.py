"""Issue 40's benchmarks of the deformation: the sizes ``fit_speed.py --parts sizes`` times
are valid settings, and the release's network behind our interface is a bijection."""

import os
import sys
from pathlib import Path

import pytest
import torch


from ompp.config import preset, with_fields  # noqa: E402


def test_model_sizes_are_settings_that_build_larger_models(monkeypatch):
    # fit_speed sets GOMP_SPINCOUNT for its own runs; keep it out of this process's others
    monkeypatch.setenv("GOMP_SPINCOUNT", os.environ.get("GOMP_SPINCOUNT", "30000"))
    from benchmarks.speed.step_parts import MODEL_SIZES
    from ompp.model.bijections import Deformation
    base = None
    for name, values in MODEL_SIZES.items():
        cfg = with_fields(preset("cpu"), values)
        n = sum(p.numel() for p in Deformation(32, cfg.grids, cfg.deform).parameters())
        if name == "cpu":
            base = n
        else:
            assert n > base, name   # every size is larger than the preset's


class _Shift(torch.nn.Module):
    """A stand-in with NVPnonlin's interface: x + t along every axis."""

    def __init__(self, n_frames, bound, device, **_):
        super().__init__()
        self.w = torch.nn.Parameter(torch.ones(()))

    def forward(self, t, f, x):
        assert t.shape == (x.shape[0], 1) and x.shape[1:3] == (1, 1)
        return x + self.w * t[:, :, None, None]

    def inverse(self, t, f, y):
        return y - self.w * t[:, :, None, None]


def test_release_adapter_passes_points_and_the_release_time_of_each_frame():
    from benchmarks.accuracy.release_judge import ReleaseDeformation
    d = ReleaseDeformation(_Shift, n_frames=4)
    x = torch.zeros(3, 3)
    t = torch.tensor([0, 1, 3])
    u = d.to_canonical(x, t)
    # the release's time of frame i is (i + 1) / T (trainer_combo.py's time_steps)
    assert torch.allclose(u[:, 0], torch.tensor([0.25, 0.5, 1.0]))
    assert torch.allclose(d(x, t, torch.tensor([3, 3, 3])), u - 1.0)


RELEASE = os.environ.get("OMPP_RELEASE_CHECKOUT")


@pytest.mark.skipif(not RELEASE, reason="no checkout of TimSong412/OmniTrackFast: set "
                    "OMPP_RELEASE_CHECKOUT to one (a clone or its git folder)")
def test_release_network_behind_our_interface_is_inverse_of_itself():
    from benchmarks.accuracy.release_judge import ReleaseDeformation, release_networks
    sys.path.insert(0, str(release_networks(Path(RELEASE))))
    from networks.nvp_nonlin import NVPnonlin
    torch.manual_seed(0)
    d = ReleaseDeformation(NVPnonlin, 32)
    with torch.no_grad():
        for p in d.parameters():
            p.add_(0.05 * torch.randn_like(p))
    x = torch.rand(500, 3) * 1.6 - 0.8
    t = torch.randint(0, 32, (500,))
    u = d.to_canonical(x, t)
    assert (u - x).abs().mean() > 1e-3   # it moves the points
    assert torch.allclose(d.from_canonical(u, t), x, atol=1e-5)
