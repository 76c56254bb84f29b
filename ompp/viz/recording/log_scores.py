"""An evaluation's scores in a recording: each metric as one plot over the clips (a line
per method, on the ``clip`` timeline), the spread over seeds as bar charts, and which clip
is which, as text."""

from __future__ import annotations

import math

from ompp.viz.colours import method_colours
from ompp.viz.recording.entities import CLIP, SCORES


def _name(text: str) -> str:
    return str(text).replace(" ", "_").replace("/", "_")


def scores_blueprint(metrics: tuple[str, ...] | list[str], spreads: tuple[str, ...] = (),
                     root: str = SCORES):
    """The layout for ``Recorder.scores``: a plot per metric, a bar chart per seed spread
    (named as in ``spreads``) and the clips' list; on the ``clip`` timeline, where the
    plots have their points (the bar charts and the list are static)."""
    import rerun.blueprint as rrb
    legend = rrb.PlotLegend(corner=rrb.components.Corner2D.RightBottom)
    views = [rrb.TimeSeriesView(origin=f"{root}/{m}", name=f"{m} by clip", plot_legend=legend)
             for m in metrics]
    views += [rrb.BarChartView(origin=f"{root}/seeds/{_name(s)}", name=f"{s}: over seeds")
              for s in spreads]
    views.append(rrb.TextDocumentView(origin=f"{root}/clips",
                                      name="clips, seed spreads" if spreads else "clips"))
    return rrb.Blueprint(rrb.Grid(*views), rrb.BlueprintPanel(state="collapsed"),
                         rrb.SelectionPanel(state="collapsed"),
                         rrb.TimePanel(state="collapsed", timeline=CLIP))


class ScoresLog:
    """The ``Recorder``'s part that logs an evaluation's scores (through its ``stream``,
    ``rr`` and ``_log_at``)."""

    def scores(self, results: dict, metrics, spreads: dict | None = None,
               root: str = SCORES) -> None:
        """``results[clip][method]``: scores with ``.get(metric)`` (``evaluate_variants``),
        as ``root/<metric>/<method>``, the k-th clip at ``clip`` k (a missing or NaN score
        leaves a gap); ``spreads[name]``: one value per seed, as the static bar chart
        ``root/seeds/<name>`` in its method's colour; the clips in order, and each spread's
        min, max and mean, as the text ``root/clips``."""
        rr = self.rr
        clips = list(results)
        methods = list(dict.fromkeys(m for r in results.values() for m in r))
        # a colour by the method's name, as in the matplotlib figures (ompp.viz.colours):
        # the viewer's own colours come from the entity path and change from plot to plot
        colours = method_colours(methods)
        for method in methods:
            colour = [colours[method]]
            for metric in metrics:
                # a dot per clip as well as the line: two clips make a line that says little
                self._log_at(f"{root}/{metric}/{_name(method)}",
                             rr.SeriesLines(colors=colour, names=[method]),
                             rr.SeriesPoints(colors=colour, names=[method], marker_sizes=[4.0]))
        for k, clip in enumerate(clips):
            self.stream.reset_time()
            self.stream.set_time(CLIP, sequence=k)
            for metric in metrics:
                for method in methods:
                    v = results[clip].get(method)
                    v = None if v is None else v.get(metric)
                    if v is not None and math.isfinite(float(v)):
                        self.stream.log(f"{root}/{metric}/{_name(method)}",
                                        rr.Scalars(float(v)))
        spread_colours = method_colours(spreads or {})
        for name, values in (spreads or {}).items():
            self._log_at(f"{root}/seeds/{_name(name)}",
                         rr.BarChart([float(v) for v in values], color=spread_colours[name]))
        listing = "\n".join(f"{k}. {clip}" for k, clip in enumerate(clips))
        # a bar chart starts at 0, where a spread of a point or two does not show: the
        # figures in the text beside it
        listing += "".join(f"\n\n{name} over {len(v)} seeds: min {min(v):.1f}, max "
                           f"{max(v):.1f}, mean {sum(v) / len(v):.1f}"
                           for name, v in (spreads or {}).items() if len(v))
        self._log_at(f"{root}/clips", rr.TextDocument(listing))
