"""The fitting notebook's controls build the config the widgets show and run with it."""

import pytest

from ompp.common.errors import OmppInputError
from ompp.config import preset

pytest.importorskip("ipywidgets", reason="the notebooks extra: pip install -e '.[notebooks]'")


def test_controls_start_at_the_base_config_and_run_with_the_widget_values():
    from ompp.viz.widgets import CONTROLS, FitControls
    base = preset("tiny")
    seen = []
    controls = FitControls(base, lambda cfg: seen.append(cfg) or "done")
    assert set(controls.widgets) == {name for name, _, _ in CONTROLS}
    assert controls.config() == base
    controls.widgets["train.lr_deform"].value = 1e-3
    controls.widgets["train.iterations"].value = 100
    controls.widgets["grids.spatial_resolutions"].value = "6, 20"
    assert controls.run() == "done"
    cfg = seen[-1]
    assert cfg.train.iterations == 100 and cfg.grids.spatial_resolutions == (6, 20)
    assert cfg.train.lr_deform == pytest.approx(1e-3)
    from ompp.config import with_iterations
    assert cfg.loss == with_iterations(base, 100).loss   # schedules scale with the steps
    assert cfg.train.lr_step == with_iterations(base, 100).train.lr_step
    controls.button.click()          # the button runs the same path
    assert len(seen) == 2 and seen[-1] == cfg


def test_controls_reach_nested_preparation_fields():
    from ompp.viz.widgets import FitControls
    base = preset("tiny")
    seen = []
    controls = FitControls(base, seen.append,
                           controls=(("prep.flow.max_gap", "int", dict(min=1, max=16)),))
    assert controls.widgets["prep.flow.max_gap"].value == base.prep.flow.max_gap == 3
    controls.widgets["prep.flow.max_gap"].value = 6
    controls.run()
    assert seen[-1].prep.flow.max_gap == 6 and seen[-1].prep.chain == base.prep.chain


def test_bad_text_is_reported_and_nothing_runs():
    from ompp.viz.widgets import FitControls, parse_ints
    seen = []
    controls = FitControls(preset("tiny"), seen.append)
    controls.widgets["grids.spatial_resolutions"].value = "12, many"
    assert controls.run() is None and seen == []
    with pytest.raises(OmppInputError, match="expected positive integers"):
        parse_ints("0, 3", "grids.spatial_resolutions")


def test_controls_show_readable_labels_and_keep_the_field_in_the_tooltip():
    from ompp.viz.widgets import CONTROLS, LABELS, FitControls
    controls = FitControls(preset("tiny"), lambda cfg: None)
    for name, _, _ in CONTROLS:
        w = controls.widgets[name]
        assert w.description == LABELS[name] and "." not in w.description
        assert w.tooltip == name


def test_sliders_call_the_figure_again_when_one_moves():
    from ompp.viz.widgets import Sliders
    seen = []
    s = Sliders(lambda n, x: seen.append((n, x)) or n * x,
                n=("count", 1, 10, 1, 3), x=("scale", 0.0, 1.0, 0.1, 0.5))
    assert seen == []                 # drawn when shown (or refreshed), not when built
    assert s.refresh() == 1.5 and seen[-1] == (3, 0.5)
    s.widgets["n"].value = 4
    assert seen[-1] == (4, 0.5) and s.result == 2.0
    assert type(s.widgets["n"]).__name__ == "IntSlider"
    assert type(s.widgets["x"]).__name__ == "FloatSlider"
    with pytest.raises(OmppInputError, match=r"expected \(label, low, high, step, start\)"):
        Sliders(lambda a: None, a=("a", 0, 1))


def test_sliders_log_each_redraw_to_a_recording(tmp_path):
    pytest.importorskip("rerun")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ompp.viz.recording import Recorder, recording_summary
    from ompp.viz.widgets import Sliders
    rec = Recorder.to_file(tmp_path / "s.rrd", blueprint=False)

    def draw(k):
        plt.figure(figsize=(2, 2))
        plt.plot([0, k])

    s = Sliders(draw, recorder=rec, k=("k", 1, 5, 1, 2))
    s.draw()
    s.widgets["k"].value = 3
    rec.close()
    got = recording_summary(tmp_path / "s.rrd")
    sliders = got["/notebook/sliders"]
    assert sliders["rows"] == 2 and "setting" in sliders["timelines"]
    assert got["/notebook/sliders/values/k"]["rows"] == 2
    rec.close()    # a second close (as at exit) does nothing
