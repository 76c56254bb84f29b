"""Every numeric setting has a valid range, checked however a config is built (issue 22)."""

import dataclasses

import pytest

import data_prep.config as prep_config
import ompp.config as config
from data_prep.ranges import describe, numeric_fields
from ompp.cli import main
from ompp.common.errors import OmppInputError
from ompp.config import PRESETS, TrainConfig, preset, with_fields, with_iterations


def config_classes():
    # every dataclass defined in data_prep.config or in the ompp.config package's modules
    mods = (prep_config, config)
    return sorted({c for m in mods for c in vars(m).values()
                   if isinstance(c, type) and dataclasses.is_dataclass(c)
                   and (c.__module__ == m.__name__
                        or c.__module__.startswith(m.__name__ + "."))},  # ompp.config.*
                  key=lambda c: c.__name__)


@pytest.mark.parametrize("cls", config_classes(), ids=lambda c: c.__name__)
def test_every_numeric_field_has_a_range(cls):
    """A field added without a range fails here, not silently at run time."""
    missing = [n for n in numeric_fields(cls) if n not in getattr(cls, "RANGES", {})]
    assert not missing, f"{cls.__name__}: no range for {missing}"
    assert all(describe(cls, n) for n in numeric_fields(cls))


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_presets_are_valid_and_scale(name):
    cfg = preset(name)
    for steps in (1, 7, 100_000):
        with_iterations(cfg, steps)


@pytest.mark.parametrize("field, value, words", [
    ("train.iterations", 0, "an integer in [1,"),
    ("train.lr_deform", -0.01, "(0, 1]"),
    ("train.lr_deform", 1000.0, "(0, 1]"),
    ("train.lr_depth", float("nan"), "(0, 1]"),
    ("train.pairs_per_batch", 0, "[1,"),
    ("prep.video.max_side", 0, "[16,"),
    ("inference.cycle_median_frames", 2, "an odd integer"),
    ("loss.w_depth", -1.0, "[0,"),
    ("train.seed", -5, "[0,"),
    ("prep.flow.cycle_threshold_px", 0.0, "(0, 100,000]"),
    ("prep.matches.dino_filters.local_radius", -1, "[0, 1,000]"),
    ("deform.n_control", 3, "even"),
    ("train.longterm_min_points", 5000, "must not exceed"),
    ("loss.longterm_schedule", ((0, 1.0), (50, -0.1)), "longterm_schedule"),
    ("loss.longterm_schedule", ((5, 1.0),), "rising from 0"),
    ("prep.flow.method", "farneback", "one of"),
    # a recording without snapshots shows nothing of the fit (issue 43)
    ("log.every", 0, "an integer in [1,"),
])
def test_out_of_range_values_are_refused_naming_the_field_and_range(field, value, words):
    with pytest.raises(OmppInputError) as e:
        with_fields(preset("tiny"), {field: value})
    assert field.split(".")[-1] in str(e.value) and words in str(e.value), str(e.value)


def test_the_python_api_checks_too():
    with pytest.raises(OmppInputError, match="train.iterations"):
        TrainConfig(iterations=0)
    with pytest.raises(OmppInputError, match="lr_depth"):
        dataclasses.replace(TrainConfig(), lr_depth=-1.0)
    with pytest.raises(OmppInputError, match="an integer"):
        TrainConfig(iterations=2.5)
    with pytest.raises(OmppInputError, match="expected a value, found None"):
        TrainConfig(seed=None)
    assert TrainConfig(iterations=1).iterations == 1   # the edges are valid


def test_set_out_of_range_is_one_line_before_any_work(tmp_path, capsys):
    rc = main(["track", str(tmp_path / "missing.mp4"), "--queries", "q.txt", "--out",
               str(tmp_path / "t.npz"), "--set", "train.lr_deform=-1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "train.lr_deform" in err[0] and "(0, 1]" in err[0]


def test_settings_lists_every_field_with_its_valid_values(capsys):
    assert main(["settings", "--preset", "tiny", "--set", "train.iterations=7"]) == 0
    out = capsys.readouterr().out
    assert "train.iterations = 7" in out
    line = next(ln for ln in out.splitlines() if ln.startswith("train.lr_deform ="))
    assert "# a number in (0, 1]" in line
    assert "# one of dis, raft" in next(ln for ln in out.splitlines()
                                        if ln.startswith("prep.flow.method ="))


def test_every_widget_control_stays_inside_its_fields_range():
    """A slider that reaches outside a field's range would fail in the user's notebook."""
    from ompp.viz.widgets import CONTROLS
    cfg = preset("cpu")
    for name, kind, opts in CONTROLS:
        if kind == "ints":
            continue   # typed text, checked by parse_ints and the range on building
        ends = (opts["min"], opts["max"])
        if kind == "log":
            ends = tuple(10.0 ** e for e in ends)
        for v in ends:
            with_fields(cfg, {name: v})   # raises OmppInputError outside the range
