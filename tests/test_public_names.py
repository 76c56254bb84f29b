"""The public contract: every name, import path, flag and file field that a README of this
project documented keeps working; old import paths with a DeprecationWarning naming the new.

The lists below are the contract. They were built from every version of README.md in the
history (``git log -p README.md``); a name may be added, never removed.
"""

import argparse
import importlib
import re
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import ompp
from ompp import _moved

REPO = Path(__file__).resolve().parents[1]

TOP_LEVEL = ["track", "Tracks", "show", "preset", "TrackerConfig", "InputError", "FitError",
             "FitInterrupted", "__version__"]
"""Names importable from ``ompp`` itself."""

DOCUMENTED_NAMES = ["ompp.evaluation.datasets.example_clip", "ompp.datasets.example_clip",
                    "ompp.model.tracker.TrackerModel", "ompp.model.TrackerModel",
                    "ompp.common.errors.OmppInputError", "ompp.errors.OmppInputError",
                    "ompp.errors.FitError", "ompp.errors.FitInterrupted",
                    "ompp.api.track", "ompp.api.Tracks", "ompp.config.preset",
                    "ompp.config.TrackerConfig", "ompp.viz.overlay.show",
                    # docs/recordings.md
                    "ompp.viz.recording.Recorder", "ompp.viz.recording.scores_blueprint",
                    "ompp.viz.recording.inputs_blueprint",
                    "ompp.viz.recording.read.recording_summary",
                    "ompp.evaluation.scores.Scores",
                    # docs/rejected-options.md
                    "ompp.fit.strategies.FitStrategy", "ompp.fit.strategies.HardExampleWeights",
                    "ompp.fit.strategies.FarFlowOutliers",
                    "ompp.fit.strategies.ClipDeformGradient"]
"""Dotted names (module path, then attribute) that README text named."""

OLD_README_MODULES = [
    "ompp._numba_kernels", "ompp.badja", "ompp.baseline", "ompp.bijections", "ompp.camera",
    "ompp.checkpoint", "ompp.datasets", "ompp.depth_maps", "ompp.divergence",
    "ompp.downloads", "ompp.errors", "ompp.evaluate", "ompp.fused_ops", "ompp.grids",
    "ompp.inference", "ompp.jobs", "ompp.kernels", "ompp.losses", "ompp.metrics",
    "ompp.model", "ompp.notebook_run", "ompp.outputs", "ompp.overlay", "ompp.piecewise",
    "ompp.plots", "ompp.progress", "ompp.queries", "ompp.records", "ompp.rerun_log",
    "ompp.sampler", "ompp.supervision", "ompp.tapvid_pickle", "ompp.training", "ompp.units",
    "ompp.viz.rerun_log", "ompp.widgets", "ompp.workdir", "ompp.config"]
"""Module files that former README module tables listed and that have moved since
(``ompp/model.py`` is now the package ``ompp.model``, which still gives its names;
``ompp/config.py`` the package ``ompp.config``, which gives every name it gave)."""

FLAGS = ["--against-chain", "--colour-by", "--dense", "--dense-stride", "--depth",
         "--depth-weights", "--device", "--dino-weights", "--flow", "--flow-weights", "--fps",
         "--from", "--grid", "--grid-frame", "--help", "--iterations", "--jobs", "--matches",
         "--mode", "--no-baseline", "--out", "--overlay", "--overlay-tracks", "--preset",
         "--queries", "--ray", "--rrd", "--seed", "--set", "--sha256", "--supervise",
         "--tapvid-size", "--threads", "--trail", "--truth", "--url", "--version", "--videos",
         "--web", "--work"]
"""Command-line flags the README used; each must be accepted by some command."""

COMMANDS = ["demo", "track", "track-many", "eval", "data", "settings", "view"]

TRACKS_FIELDS = ["tracks", "occluded", "queries", "confidence"]
"""Arrays of the ``.npz`` that ``ompp track`` writes (``grid_shape`` too, for dense runs)."""


def _resolve(dotted: str):
    parts = dotted.split(".")
    for k in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:k]))
        except ModuleNotFoundError:
            continue
        for attr in parts[k:]:
            obj = getattr(obj, attr)
        return obj
    raise ModuleNotFoundError(dotted)


@pytest.mark.parametrize("name", TOP_LEVEL)
def test_top_level_names(name):
    assert getattr(ompp, name) is not None
    assert name in ompp.__all__


def test_the_error_types_are_the_ones_raised():
    from ompp.common.errors import OmppInputError
    assert ompp.InputError is OmppInputError and issubclass(ompp.InputError, ValueError)
    with pytest.raises(ompp.InputError, match="does not exist"):
        ompp.Tracks.load("/nonexistent/tracks.npz")


@pytest.mark.parametrize("dotted", DOCUMENTED_NAMES)
def test_documented_names_resolve(dotted):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        assert _resolve(dotted) is not None


@pytest.mark.parametrize("old", sorted(_moved.MOVED))
def test_old_module_paths_warn_and_give_the_new_module(old):
    new = _moved.MOVED[old]
    sys.modules.pop(old, None)
    with pytest.warns(DeprecationWarning, match=re.escape(new)):
        mod = importlib.import_module(old)
    assert mod is importlib.import_module(new)


def test_the_changelog_names_every_deprecated_alias_and_the_release_that_removes_it():
    from ompp.common.options import REMOVED_IN
    text = (Path(__file__).parents[1] / "CHANGELOG.md").read_text()
    assert f"## Deprecated: removed in {REMOVED_IN}" in text
    missing = [old for old in _moved.MOVED if f"`{old}`" not in text]
    assert not missing, missing
    for name in ("ompp.model.TrackerModel", "RunOptions", "EvalOptions", "OverlayStyle",
                 "loss.hard_weight_max", "loss.flow_outlier_factor", "train.deform_grad_clip"):
        assert name in text, name
    old = sorted(_moved.MOVED)[0]
    sys.modules.pop(old, None)
    with pytest.warns(DeprecationWarning, match=f"goes in {re.escape(REMOVED_IN)}"):
        importlib.import_module(old)


def test_old_model_names_warn():
    from ompp.model.tracker import TrackerModel
    with pytest.warns(DeprecationWarning, match="ompp.model.tracker"):
        from ompp.model import TrackerModel as old
    assert old is TrackerModel


def test_every_module_the_readme_lists_imports():
    """Every module path the README and the docs name imports (the module table moved from
    README.md to docs/architecture.md)."""
    readme = "".join(p.read_text() for p in [REPO / "README.md", *(REPO / "docs").glob("*.md")])
    paths = sorted(set(re.findall(r"\b((?:ompp|data_prep)/[A-Za-z_/]+)\.py", readme)))
    assert len(paths) > 50
    for p in paths:
        importlib.import_module(p.replace("/", "."))


@pytest.mark.parametrize("old", OLD_README_MODULES)
def test_every_module_a_former_readme_listed_imports(old):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        importlib.import_module(old)


def _option_strings() -> set[str]:
    from ompp.cli.parser import parser
    p = parser()
    found = {o for a in p._actions for o in a.option_strings}
    sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    assert set(COMMANDS) <= set(sub.choices)
    for sp in sub.choices.values():
        found |= {o for a in sp._actions for o in a.option_strings}
    return found


def test_documented_flags_are_accepted():
    missing = sorted(set(FLAGS) - _option_strings())
    assert not missing, missing


def test_tracks_file_fields(tmp_path):
    t = ompp.Tracks(np.zeros((2, 3, 2), np.float32), np.zeros((2, 3), bool),
                    np.zeros((2, 3)), confidence=np.ones((2, 3), np.float32))
    with np.load(t.save(tmp_path / "t.npz")) as z:
        assert set(TRACKS_FIELDS) <= set(z.files)
