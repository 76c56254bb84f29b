"""matplotlib figures of results: metric bars per video and variant, seed spreads, loss
curves. Each returns the figure, so a notebook shows it and a script can save it."""

from __future__ import annotations

import numpy as np

from ompp.fit.records import StepRecord


def metric_bars(results: dict, metric: str = "AJ", title: str = "", mean: bool = True):
    """results[video][variant] = ``Scores`` -> grouped bars of ``metric``, with the mean over
    the videos as the last group where ``mean``."""
    import matplotlib.pyplot as plt

    from ompp.viz.colours import method_colours
    videos = list(results)
    variants = list(dict.fromkeys(v for r in results.values() for v in r))
    colours = method_colours(variants)   # the recordings' colours (Recorder.scores)
    groups = videos + ["mean"] * mean
    width = 0.8 / max(len(variants), 1)
    fig, ax = plt.subplots(figsize=(max(6, 1.2 * len(groups) + 2) + 2, 3.5))
    for k, var in enumerate(variants):
        vals = [results[v][var].get(metric, np.nan) if var in results[v] else np.nan
                for v in videos]
        if mean:
            vals.append(float(np.nanmean(vals)))
        ax.bar(np.arange(len(groups)) + (k - (len(variants) - 1) / 2) * width, vals, width,
               label=var, color=np.array(colours[var]) / 255)
    ax.set_xticks(np.arange(len(groups)), groups, rotation=20)
    ax.set_ylabel(metric)
    ax.set_title(title or f"{metric} per video")
    # beside the axes, not over the bars
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    return fig


def seed_spread(values: dict[str, list[float]], metric: str = "delta_avg"):
    """values[label] = one ``metric`` per seed -> the seeds as dots over a min-max bar, in
    the colour of the label's method (``ompp.viz.colours.method_of``), as in the bars and
    the recording."""
    import matplotlib.pyplot as plt
    from ompp.viz.colours import method_colours
    colours = method_colours(values)
    fig, ax = plt.subplots(figsize=(5, 3))
    for k, (name, vals) in enumerate(values.items()):
        v = np.asarray(vals, np.float64)
        ax.plot([k, k], [v.min(), v.max()], color="0.7", lw=6, solid_capstyle="round")
        ax.scatter(np.full(len(v), k), v, zorder=3, color=np.array(colours[name]) / 255)
    ax.set_xticks(range(len(values)), list(values))
    ax.set_ylabel(metric)
    ax.set_title(f"{metric} over seeds")
    fig.tight_layout()
    return fig


LINE_STYLES = ("-", "--", ":", "-.")
"""Loss curves cycle through these as well as colours, so a term that runs on top of
another (the pixel term on its flow part) still shows."""


def loss_curves(history: list[StepRecord], terms: tuple[str, ...] | None = None,
                title: str = "loss terms over the fit",
                events: list[tuple[int, str]] | None = None):
    """Per-step loss terms of a fit's history (``FitResult.history``), log scale, each with
    its own colour and dash; ``events`` (``ompp.fit.schedule.schedule_events``) as dotted
    vertical lines, numbered, with what each changes listed under the plot."""
    import matplotlib.pyplot as plt
    terms = terms or tuple(history[0].losses)
    steps = [r.step for r in history]
    fig, ax = plt.subplots(figsize=(7.5, 3))
    shown = 0
    for k in terms:
        v = np.array([r.losses.get(k, np.nan) for r in history], np.float64)
        if np.nanmax(np.abs(v), initial=0) > 0:
            ax.plot(steps, np.abs(v), label=k, lw=1.2 if shown % 2 == 0 else 1.8,
                    ls=LINE_STYLES[shown % len(LINE_STYLES)])
            shown += 1
    ax.set_yscale("log")
    ax.set_title(title)
    ax.set_ylabel("loss (log scale)")
    ax.set_xlabel("step")
    at = {}
    for step, what in events or ():
        at.setdefault(step, []).append(what)       # one line per step, however many events
    for k, step in enumerate(at):
        ax.axvline(step, color="0.5", ls=":", lw=1)
        ax.annotate(str(k + 1), (step, 1.0), xycoords=("data", "axes fraction"),
                    xytext=(2, -10), textcoords="offset points", fontsize=7, color="0.3")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))  # off the curves
    if at:
        listing = "\n".join(f"{k + 1}: step {step}, {', '.join(whats)}"
                             for k, (step, whats) in enumerate(at.items()))
        fig.set_figheight(3 + 0.16 * len(at))
        bottom = 0.16 * len(at) / (3 + 0.16 * len(at)) + 0.02
        fig.text(0.01, 0.01, listing, fontsize=7, color="0.3", va="bottom")
        fig.tight_layout(rect=(0, bottom, 1, 1))
    else:
        fig.tight_layout()
    return fig


def match_filter_figure(frame_i: np.ndarray, frame_j: np.ndarray, stages, max_lines: int = 400):
    """Frames i and j side by side with a line per long-term match between its two ends:
    green the matches every filter kept, and in a colour per filter those it removed.
    ``stages`` is ``data_prep.prepare.match_stages``' list of (name, (N, 4) x_i, y_i, x_j, y_j,
    cosines), each stage's survivors; at most ``max_lines`` lines per colour."""
    import matplotlib.pyplot as plt

    from data_prep.match_filters import removals
    from ompp.viz.overlay import KEPT_COLOUR, removed_colour
    w = frame_i.shape[1]
    fig, ax = plt.subplots(figsize=(12, 3.8))
    ax.imshow(np.concatenate([frame_i, frame_j], 1))

    def draw(xy, colour, label, kept):
        pick = xy[:: max(1, len(xy) // max_lines)]
        # kept matches thin and faint underneath; removed ones thick, on top, with a cross
        # at each end, so that the few a filter takes out stand out from the many it keeps
        style = (dict(lw=0.6, alpha=0.45, zorder=2) if kept else
                 dict(lw=1.6, alpha=0.95, zorder=3, marker="x", ms=5, mew=1.5))
        for k, (x0, y0, x1, y1) in enumerate(pick):
            ax.plot([x0, x1 + w], [y0, y1], color=colour, label=label if k == 0 else None,
                    **style)
        if not len(pick):
            ax.plot([], [], color=colour, label=label, **style)

    draw(stages[-1][1], np.array(KEPT_COLOUR) / 255, f"kept: {len(stages[-1][1])}", True)
    for n, name, gone in removals(stages):
        draw(gone, np.array(removed_colour(n)) / 255, f"removed by {name}: {len(gone)}", False)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    ax.axis("off")
    fig.tight_layout()
    return fig



def match_stage_bars(stages):
    """Matches left after each filter of ``data_prep.prepare.match_stages``' list, as
    horizontal bars (names read without overlap), each labelled with its count and how many
    that filter removed."""
    import matplotlib.pyplot as plt
    names = [s[0] for s in stages]
    counts = [len(s[1]) for s in stages]
    fig, ax = plt.subplots(figsize=(7, 0.45 * len(stages) + 1.0))
    ax.barh(range(len(stages)), counts, color="tab:green")
    ax.set_yticks(range(len(stages)), labels=names)
    ax.invert_yaxis()
    for k, n in enumerate(counts):
        text = f"{n}" if k == 0 else f"{n}  (-{counts[k - 1] - n})"
        ax.text(n, k, " " + text, va="center", fontsize=9)
    ax.set_xlim(0, 1.25 * max(counts + [1]))
    ax.set_xlabel("matches left after the stage")
    fig.tight_layout()
    return fig


def point_path_figure(frame, path, title: str = ""):
    """A picked pixel's path (``ompp.run.pick.PointPath``) over ``frame`` (H, W, 3), the
    query's frame: a line through its positions in every frame, filled dots where it is
    visible and rings where it is hidden, the query as a star; beside it, the point's depth
    and the surface in front of it over the frames, the hidden frames shaded."""
    import matplotlib.pyplot as plt
    t, x, y = path.query
    frames = np.arange(len(path.xy))
    vis = ~path.occluded
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(13, 3.8),
                                  gridspec_kw=dict(width_ratios=(1.2, 1)))
    ax.imshow(frame)
    ax.plot(path.xy[:, 0], path.xy[:, 1], color="yellow", lw=1)
    ax.scatter(*path.xy[vis].T, s=18, color="yellow", label="visible", zorder=3)
    ax.scatter(*path.xy[~vis].T, s=30, facecolors="none", edgecolors="red", label="hidden",
               zorder=3)
    ax.scatter([x], [y], marker="*", s=160, color="white", edgecolors="black",
               label=f"picked in frame {t}", zorder=4)
    ax.set_title(title or f"the path of pixel ({x:.0f}, {y:.0f}) of frame {t}")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.axis("off")
    for f in frames[~vis]:
        ax2.axvspan(f - 0.5, f + 0.5, color="0.88", lw=0)
    ax2.plot(frames, path.depth, color="tab:blue", label="the point's depth")
    ax2.plot(frames, path.surface, color="tab:orange", ls="--",
             label="the surface where it lands")
    ax2.set_xlabel("frame (grey: hidden)")
    ax2.set_ylabel("depth (scene units)")
    ax2.set_title("depth test: hidden where the point lies beyond the surface")
    ax2.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    return fig
