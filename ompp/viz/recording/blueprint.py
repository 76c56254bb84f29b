"""The viewer's layouts: the default one for a recording of a fit, and one for the
prepared inputs alone."""

from __future__ import annotations

from ompp.viz.recording.entities import (
    COMMAND, CONFIG, CORRESPONDENCES, DEPTH, DEPTH_PRIOR, FLOW, FRAME, GRAD_NORM, ITERATION,
    LOG_LOSS, LOSS, LR, MATCHES, METRICS, OCCLUSION, RESIDUALS, RESIDUAL_BY_FRAME, RGB, VIDEO)


def default_blueprint():
    """Loss curves on a log10 scale (and, in tabs, the linear losses, learning rates,
    gradient norms, correspondence counts) beside the frames with tracks (and the ground
    truth where known); below, in tabs: depth, prior and occlusion; where the fit misses its
    flow (probe points coloured by their miss, and each frame's mean miss); the prepared flows with
    their cycle masks; the long-term matches; the run's config, command and metrics. It opens
    on the ``iteration`` timeline: the views then show the last frame as the fit goes; on
    the ``frame`` timeline they replay the video at the latest snapshot, with the final
    tracks."""
    import rerun.blueprint as rrb
    legend = rrb.PlotLegend(corner=rrb.components.Corner2D.RightTop)

    def series(origin, name):
        return rrb.TimeSeriesView(origin=origin, name=name, plot_legend=legend)

    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(
                rrb.Vertical(
                    rrb.Tabs(
                        series(LOG_LOSS, "loss terms (log10)"),
                        series(LOSS, "loss terms"),
                    ),
                    rrb.Tabs(
                        series(GRAD_NORM, "gradient norms"),
                        series(LR, "learning rates"),
                        series(CORRESPONDENCES, "correspondences"),
                    ),
                    row_shares=[2, 1],
                ),
                rrb.Spatial2DView(origin=VIDEO, name="frames and tracks",
                                  contents=[f"+ /{VIDEO}/**", f"- /{RESIDUALS}"]),
            ),
            rrb.Tabs(
                rrb.Horizontal(
                    rrb.Spatial2DView(origin=DEPTH, name="depth (optimised)"),
                    rrb.Spatial2DView(origin=DEPTH_PRIOR, name="depth prior"),
                    rrb.Spatial2DView(origin=OCCLUSION,
                                      name="occlusion of the middle frame's grid"),
                    name="depth and occlusion",
                ),
                rrb.Horizontal(
                    rrb.Spatial2DView(origin=VIDEO, name="flow residual per point",
                                      contents=[f"+ /{RGB}", f"+ /{RESIDUALS}"]),
                    rrb.BarChartView(origin=RESIDUAL_BY_FRAME,
                                     name="mean flow residual by frame (px)"),
                    name="where the fit misses",
                ),
                rrb.Horizontal(
                    rrb.Spatial2DView(origin=f"{FLOW}/colour", name="flow t -> t+1"),
                    rrb.Spatial2DView(origin=f"{FLOW}/cycle_mask", name="its cycle mask"),
                    name="prepared flows",
                ),
                rrb.Spatial2DView(origin=MATCHES, name="long-term matches"),
                rrb.Horizontal(
                    rrb.TextDocumentView(origin=METRICS, name="metrics"),
                    rrb.TextDocumentView(origin=CONFIG, name="config"),
                    rrb.TextDocumentView(origin=COMMAND, name="command"),
                    name="run",
                ),
            ),
            row_shares=[3, 2],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline=ITERATION),
    )


def inputs_blueprint():
    """What the preparation made, for a notebook that logs it alone (``frames``,
    ``flows``, ``matches``): the frames, the flow t -> t+1 beside its cycle mask, and the
    long-term matches drawn on their pairs' frames; on the ``frame`` timeline. Rerun's own
    layout would show the matches' frames without their lines, which are entities of
    their own under ``prep/matches``."""
    import rerun.blueprint as rrb
    return rrb.Blueprint(
        rrb.Grid(
            rrb.Spatial2DView(origin=VIDEO, name="frames"),
            rrb.Spatial2DView(origin=f"{FLOW}/colour", name="flow t -> t+1"),
            rrb.Spatial2DView(origin=f"{FLOW}/cycle_mask", name="its cycle mask"),
            rrb.Spatial2DView(origin=MATCHES, name="long-term matches"),
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline=FRAME),
    )
