"""The viewer's layouts: the default one for a recording of a fit, and one for the
prepared inputs alone."""

from __future__ import annotations

from ompp.viz.recording.entities import (
    COMMAND, CONFIG, CORRESPONDENCES, DEPTH, DEPTH_PRIOR, FLOW, FRAME, GRAD_NORM, ITERATION,
    LOG_LOSS, LOSS, LR, MATCHES, METRICS, OCCLUSION, RESIDUALS, RESIDUAL_BY_FRAME, RGB, VIDEO)


LOWER_TABS = ("depth and occlusion", "where the fit misses", "prepared flows",
              "long-term matches", "run")
"""The lower row's tabs, in order; ``default_blueprint(lower_tab=...)`` opens one."""


def default_blueprint(lower_tab: str = LOWER_TABS[0], recordings_panel: bool = False):
    """Loss curves on a log10 scale (and, in tabs, the linear losses, learning rates,
    gradient norms, correspondence counts) beside the frames with tracks (and the ground
    truth where known); below, in tabs: depth, prior and occlusion; where the fit misses its
    flow (probe points coloured by their miss, and each frame's mean miss); the prepared flows with
    their cycle masks; the long-term matches; the run's config, command and metrics. It opens
    on the ``iteration`` timeline: the views then show the last frame as the fit goes; on
    the ``frame`` timeline they replay the video at the latest snapshot, with the final
    tracks.

    ``lower_tab`` (one of ``LOWER_TABS``) is the lower row's open tab and
    ``recordings_panel`` shows the panel that lists the open recordings: a picture of the
    viewer opens on the view it is about without clicks on a canvas."""
    import rerun.blueprint as rrb
    if lower_tab not in LOWER_TABS:
        raise ValueError(f"lower_tab: expected one of {LOWER_TABS}, found {lower_tab!r}")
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
                    name=LOWER_TABS[0],
                ),
                rrb.Horizontal(
                    rrb.Spatial2DView(origin=VIDEO, name="flow residual per point",
                                      contents=[f"+ /{RGB}", f"+ /{RESIDUALS}"]),
                    rrb.BarChartView(origin=RESIDUAL_BY_FRAME,
                                     name="mean flow residual by frame (px)"),
                    name=LOWER_TABS[1],
                ),
                rrb.Horizontal(
                    rrb.Spatial2DView(origin=f"{FLOW}/colour", name="flow t -> t+1"),
                    rrb.Spatial2DView(origin=f"{FLOW}/cycle_mask", name="its cycle mask"),
                    name=LOWER_TABS[2],
                ),
                rrb.Spatial2DView(origin=MATCHES, name=LOWER_TABS[3]),
                rrb.Horizontal(
                    rrb.TextDocumentView(origin=METRICS, name="metrics"),
                    rrb.TextDocumentView(origin=CONFIG, name="config"),
                    rrb.TextDocumentView(origin=COMMAND, name="command"),
                    name=LOWER_TABS[4],
                ),
                active_tab=LOWER_TABS.index(lower_tab),
            ),
            row_shares=[3, 2],
        ),
        rrb.BlueprintPanel(state="expanded" if recordings_panel else "collapsed"),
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


def lifted_blueprint(cloud: str):
    """A notebook's view of a frame lifted to 3-D: the point cloud at entity ``cloud``
    in a 3-D view of its own beside the frames and the depth prior, on the ``frame``
    timeline. Rerun's own layout would root a 3-D view at ``/``, where the 2-D images
    (which have no camera of their own there) make it report an error."""
    import rerun.blueprint as rrb
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin=cloud, name="the frame lifted to 3-D"),
            rrb.Vertical(
                rrb.Spatial2DView(origin=VIDEO, name="frames"),
                rrb.Spatial2DView(origin=DEPTH_PRIOR, name="depth prior"),
            ),
            column_shares=[3, 2],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline=FRAME),
    )
