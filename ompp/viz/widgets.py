"""ipywidgets controls: the fitting notebook's hyperparameters, and sliders that redraw a
figure in the step-by-step notebooks.

``FitControls(base, run)`` shows a slider or text box per field of ``CONTROLS`` (or of its
``controls``: any dotted config name, ``prep.flow.max_gap`` too; with a readable label, the
field in its tooltip) and a button; the button (or ``controls.run()``, which is what a
notebook run without a browser calls) builds the config with
``ompp.config.with_fields`` and calls ``run(config)``. ``Sliders(update, ...)`` calls
``update(**values)`` once and again whenever a slider moves, its output (a figure) shown
under the sliders. ipywidgets is imported when controls are built, so the library imports
without it.
"""

from __future__ import annotations

from typing import Callable

from ompp.common.errors import OmppInputError
from ompp.config import TrackerConfig, field_value, with_fields

LABELS = {
    "train.iterations": "fitting steps",
    "train.lr_deform": "learning rate, deformation",
    "train.lr_depth": "learning rate, depth maps",
    "train.longterm_pairs": "long-term pairs per step",
    "loss.w_pixel": "weight: pixel error",
    "loss.w_depth": "weight: depth consistency",
    "loss.w_depth_prior": "weight: depth prior",
    "loss.w_depth_grad": "weight: depth smoothness",
    "grids.temporal_divisor": "temporal grid: frames per node",
    "grids.temporal_multipliers": "temporal grid: resolutions (x)",
    "grids.spatial_resolutions": "spatial grids: resolutions",
    "deform.n_blocks": "coupling blocks",
}
"""What a control shows beside it (its config field is in the tooltip)."""

# (config field, widget kind, widget options); "log" sliders take base-10 exponents
CONTROLS: tuple[tuple[str, str, dict], ...] = (
    ("train.iterations", "int", dict(min=20, max=3000, step=20)),
    ("train.lr_deform", "log", dict(min=-4.0, max=-1.0, step=0.1)),
    ("train.lr_depth", "log", dict(min=-4.0, max=-1.0, step=0.1)),
    ("train.longterm_pairs", "int", dict(min=0, max=128, step=4)),
    ("loss.w_pixel", "log", dict(min=-2.0, max=2.0, step=0.1)),
    ("loss.w_depth", "log", dict(min=-1.0, max=3.0, step=0.1)),
    ("loss.w_depth_prior", "log", dict(min=-2.0, max=2.0, step=0.1)),
    ("loss.w_depth_grad", "log", dict(min=-2.0, max=2.0, step=0.1)),
    ("grids.temporal_divisor", "int", dict(min=2, max=60, step=1)),
    ("grids.temporal_multipliers", "ints", {}),
    ("grids.spatial_resolutions", "ints", {}),
    ("deform.n_blocks", "int", dict(min=1, max=10, step=1)),
)


def parse_ints(text: str, name: str) -> tuple[int, ...]:
    """``"12, 96"`` -> (12, 96); anything else is an error naming the field."""
    try:
        values = tuple(int(v) for v in text.replace(",", " ").split())
    except ValueError:
        values = ()
    if not values or min(values) < 1:
        raise OmppInputError(f"{name}: expected positive integers separated by commas, "
                             f"found {text!r}")
    return values


def _widget(kind: str, value, label: str, options: dict, tooltip: str | None = None):
    import ipywidgets as w
    style = dict(description=label, style={"description_width": "220px"},
                 description_allow_html=False, tooltip=tooltip or label,
                 layout=w.Layout(width="520px"), continuous_update=False)
    if kind == "int":
        return w.IntSlider(value=value, **options, **style)
    if kind == "float":
        return w.FloatSlider(value=value, **options, **style)
    if kind == "log":
        return w.FloatLogSlider(value=value, base=10, **options, readout_format=".1e", **style)
    if kind == "ints":
        style.pop("continuous_update")
        return w.Text(value=", ".join(str(v) for v in value), **style)
    raise ValueError(f"unknown control kind {kind!r}")


class FitControls:
    """Widgets for ``CONTROLS``, starting at the values of ``base``, and a button that runs
    ``run(config)`` with its output shown under the controls."""

    def __init__(self, base: TrackerConfig, run: Callable[[TrackerConfig], object],
                 controls: tuple[tuple[str, str, dict], ...] = CONTROLS):
        import ipywidgets as w
        self.base = base
        self._run = run
        self._kinds = {name: kind for name, kind, _ in controls}
        self.widgets = {}
        for name, kind, options in controls:
            value = field_value(base, name)
            self.widgets[name] = _widget(kind, value, LABELS.get(name, name), options, name)
        self.button = w.Button(description="fit with these settings", button_style="primary",
                               layout=w.Layout(width="520px"))
        self.output = w.Output()
        self.button.on_click(lambda _: self.run(in_output_area=True))

    def values(self) -> dict[str, object]:
        """{"section.field": value} as the widgets show them now."""
        out = {}
        for name, widget in self.widgets.items():
            v = widget.value
            out[name] = parse_ints(v, name) if self._kinds[name] == "ints" else v
        return out

    def config(self) -> TrackerConfig:
        """The base config with the widgets' values (``with_fields``: a new number of
        iterations scales the step schedules with it, as ``--iterations`` does, so a short
        fit keeps its proportions)."""
        return with_fields(self.base, self.values())

    def run(self, in_output_area: bool = False):
        """Run with the current settings; errors in the settings print as its output.
        The button's runs print into the output area under the controls; a run called from
        a cell prints as that cell's output (capturing into the widget while a cell runs
        left nbclient waiting, now and then, until the cell's timeout, as with ``Sliders``)."""
        if not in_output_area:
            return self._run_now()
        with self.output:
            return self._run_now()

    def _run_now(self):
        try:
            cfg = self.config()
        except OmppInputError as e:
            print(f"error: {e}")
            return None
        return self._run(cfg)

    def panel(self):
        import ipywidgets as w
        return w.VBox([*self.widgets.values(), self.button, self.output])

    def _ipython_display_(self):
        from IPython.display import display
        display(self.panel())


class Sliders:
    """A slider per keyword, ``name=(label, low, high, step, start)`` (integers when all
    four numbers are integers), and ``update(**values)`` called when shown and whenever one
    moves, with what it prints or plots shown under the sliders: a figure a reader can play
    with. ``values`` is the current setting; ``result`` what the last ``update`` returned.

    With a ``recorder`` (``ompp.viz.recording.Recorder``) every redraw is also logged: the figure
    as an image at ``path`` and each slider's value at ``path/values/<name>``, on a
    ``setting`` timeline counting the redraws, so the recording follows the sliders."""

    def __init__(self, update: Callable[..., object], recorder=None,
                 path: str = "notebook/sliders", **specs: tuple):
        import ipywidgets as w
        self._update = update
        self.recorder, self.path, self.redraws = recorder, path, 0
        self.widgets = {}
        for name, spec in specs.items():
            if len(spec) != 5:
                raise OmppInputError(f"slider {name!r}: expected (label, low, high, step, "
                                     f"start), found {spec!r}")
            label, low, high, step, start = spec
            whole = all(isinstance(v, int) and not isinstance(v, bool)
                        for v in (low, high, step, start))
            kind = "int" if whole else "float"
            self.widgets[name] = _widget(kind, start, label, dict(min=low, max=high, step=step),
                                         name)
        self.output = w.Output()
        for widget in self.widgets.values():
            widget.observe(lambda _: self.refresh(), names="value")
        self.result = None

    @property
    def values(self) -> dict[str, float]:
        return {k: v.value for k, v in self.widgets.items()}

    def draw(self):
        """Call ``update`` with the sliders' values and show (and record) what it draws,
        where output goes now."""
        import matplotlib.pyplot as plt
        self.result = self._update(**self.values)
        if self.recorder is not None and plt.get_fignums():
            self._record(plt.gcf())
        plt.show()
        return self.result

    def refresh(self):
        """Redraw into the sliders' output area, replacing the figure shown there."""
        self.output.clear_output()
        with self.output:
            return self.draw()

    def _record(self, fig) -> None:
        import numpy as np
        fig.canvas.draw()
        img = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
        self.recorder.image(self.path, img, iteration=self.redraws, timeline="setting")
        for name, value in self.values.items():
            self.recorder.series(f"{self.path}/values/{name}", [float(value)],
                                 timeline="setting", start=self.redraws)
        self.redraws += 1

    def _ipython_display_(self):
        # the first figure is an ordinary output of the cell (a headless run, as in CI,
        # keeps it); moving a slider redraws into the output area under the sliders
        import ipywidgets as w
        from IPython.display import display
        display(w.VBox([*self.widgets.values(), self.output]))
        self.draw()

