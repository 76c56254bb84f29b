"""Issue 40's rung 4: the authors' deformation network, fitted to our inputs, as a judge.

    python benchmarks/accuracy/release_judge.py --release DIR [ompp eval arguments ...]
    python benchmarks/accuracy/release_judge.py --release DIR --step-cost

e.g. ``python benchmarks/accuracy/release_judge.py --release ~/OmniTrackFast
../shared/data/tapvid_davis_32f --videos parkour --preset cpu --work WORK --against-chain
--out parkour.json``.

``DIR`` is a checkout of the release (``git clone
https://github.com/TimSong412/OmniTrackFast``) or its bare git folder; it is run from
there, never copied into ours. Its ``networks/nvp_nonlin.py::NVPnonlin`` (six coupling
layers with monotonic piecewise-linear 1-D maps, ``MultiResBiplane`` conditioners at
spatial resolutions 12 and 96, temporal grids T//20 x (1, 5, 13) of 16 channels, built as
``trainer_combo.py`` builds it: ``feat_dim`` 32, ``net_layer`` 3) stands in for our
``Deformation`` inside ``TrackerModel``; everything else is ours: the prepared scene, the
depth maps, the sampler, the losses and their schedules, the tracking and the scoring. So
the score says whether our network is where a loss on fast motion comes from (same inputs,
same losses, same steps); the release's losses stay in its trainer, which cannot run without
CUDA and its dataset layout (``benchmarks/results/model_and_inputs/measurements.md``).

The release's points live in its scene bound, which it normalises to [-1, 1] before its
layers; ours arrive normalised already, so its bound is set to [-1, 1] (its normalisation is
then the identity). Its time of frame i is (i + 1) / T, as ``trainer_combo.py``'s
``time_steps``. ``deform.impl`` is set to ``reference`` (our fused path is for our block).
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

import torch
from torch import Tensor, nn

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

RELEASE_SETTINGS = dict(n_layers=6, feature_dim=32, t_dim=16, multires=True, base_res=12,
                        net_layer=3)
"""``trainer_combo.py``'s ``NVPnonlin(...)`` call with the release configs' values
(``configs/release/*.txt``: ``feat_dim = 32``, ``multires = True``, ``triplane_res = 12``,
``net_layer = 3``)."""


def release_networks(release: Path) -> Path:
    """A folder holding the release's ``networks`` package: ``release`` itself when it is a
    checkout, else the package read out of its git folder into a temporary one."""
    if (release / "networks" / "nvp_nonlin.py").is_file():
        return release
    out = Path(tempfile.mkdtemp(prefix="omnitrack-release-"))
    archive = subprocess.run(["git", f"--git-dir={release}", "archive", "HEAD", "networks"],
                             check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(out)], input=archive, check=True)
    return out


class ReleaseDeformation(nn.Module):
    """The release's ``NVPnonlin`` behind our ``Deformation``'s interface: points (N, 3)
    in the normalised scene space, frames (N,) as integers."""

    impl = "reference"
    fused = False

    def __init__(self, net_cls, n_frames: int):
        super().__init__()
        bound = torch.tensor([[-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]])
        self.net = net_cls(n_frames=n_frames, bound=bound, device="cpu", **RELEASE_SETTINGS)
        self.n_frames = n_frames

    def _time(self, t: Tensor) -> Tensor:
        return ((t.float() + 1.0) / self.n_frames)[:, None]

    def to_canonical(self, x: Tensor, t: Tensor) -> Tensor:
        """x: (N, 3) in frames t (N,) -> (N, 3) canonical."""
        return self.net.forward(self._time(t), None, x[:, None, None, :]).reshape(-1, 3)

    def from_canonical(self, u: Tensor, t: Tensor) -> Tensor:
        """u: (N, 3) canonical -> (N, 3) in frames t (N,)."""
        return self.net.inverse(self._time(t), None, u[:, None, None, :]).reshape(-1, 3)

    def forward(self, x: Tensor, t_src: Tensor, t_dst: Tensor) -> Tensor:
        return self.from_canonical(self.to_canonical(x, t_src), t_dst)


def use_release_network(release: Path) -> None:
    """Make every ``TrackerModel`` built in this process carry the release's network."""
    sys.path.insert(0, str(release_networks(release)))
    from networks.nvp_nonlin import NVPnonlin   # the release's, from its checkout

    import ompp.model.tracker as tracker

    def deformation(n_frames, grids, cfg, seed=0):
        torch.manual_seed(seed)   # its layers draw their masks and weights from torch's RNG
        return ReleaseDeformation(NVPnonlin, n_frames)

    tracker.Deformation = deformation


def step_cost(release: Path, n: int = 16384, rounds: int = 8) -> None:
    """One ``cpu`` training step (n correspondences, one thread) with our network and with
    the release's, taken in turn in this process: what the judge's fit costs against ours."""
    from benchmarks.speed.timing import medians_in_turn, step_timer
    from ompp.config import preset, with_fields
    torch.set_num_threads(1)
    cfg = with_fields(preset("cpu"), {"deform.impl": "reference"})
    ours_fast = step_timer(preset("cpu"), "cpu")
    ours = step_timer(cfg, "cpu")
    use_release_network(release)
    theirs = step_timer(cfg, "cpu")
    med = medians_in_turn({"ours (fast path)": lambda k: ours_fast(n, k),
                            "ours (reference path)": lambda k: ours(n, k),
                            "release network": lambda k: theirs(n, k)}, rounds)
    for key, v in med.items():
        print(f"[judge] {key:22s} step {1e3 * v:6.0f} ms  x{v / med['ours (fast path)']:.2f}")


def main() -> int:
    args = sys.argv[1:]
    if "--release" not in args:
        print(__doc__)
        return 2
    k = args.index("--release")
    release = Path(args[k + 1]).expanduser()
    rest = args[:k] + args[k + 2:]
    if rest == ["--step-cost"]:
        step_cost(release)
        return 0
    use_release_network(release)
    from ompp.cli import main as ompp_main
    return ompp_main(["eval", *rest, "--set", "deform.impl=reference", "--jobs", "1"])


if __name__ == "__main__":
    sys.exit(main())
