"""matplotlib figures of results: metric bars per video and variant, seed spreads, loss
curves. Each returns the figure, so a notebook shows it and a script can save it."""

from __future__ import annotations

import numpy as np

from ompp.records import StepRecord


def metric_bars(results: dict[str, dict[str, dict]], metric: str = "AJ", title: str = ""):
    """results[video][variant] = metrics -> grouped bars of ``metric``, with the mean over
    the videos as the last group."""
    import matplotlib.pyplot as plt
    videos = list(results)
    variants = list(dict.fromkeys(v for r in results.values() for v in r))
    groups = videos + ["mean"]
    width = 0.8 / max(len(variants), 1)
    fig, ax = plt.subplots(figsize=(max(6, 1.2 * len(groups) + 2), 3.5))
    for k, var in enumerate(variants):
        vals = [results[v][var][metric] if var in results[v] else np.nan for v in videos]
        vals.append(float(np.nanmean(vals)))
        ax.bar(np.arange(len(groups)) + (k - (len(variants) - 1) / 2) * width, vals, width,
               label=var)
    ax.set_xticks(np.arange(len(groups)), groups, rotation=20)
    ax.set_ylabel(metric)
    ax.set_title(title or f"{metric} per video")
    ax.legend(fontsize=8, ncol=min(4, len(variants)))
    fig.tight_layout()
    return fig


def seed_spread(values: dict[str, list[float]], metric: str = "delta_avg"):
    """values[method] = one ``metric`` per seed -> the seeds as dots over a min-max bar."""
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(5, 3))
    for k, (name, vals) in enumerate(values.items()):
        v = np.asarray(vals, np.float64)
        ax.plot([k, k], [v.min(), v.max()], color="0.7", lw=6, solid_capstyle="round")
        ax.scatter(np.full(len(v), k), v, zorder=3)
    ax.set_xticks(range(len(values)), list(values))
    ax.set_ylabel(metric)
    ax.set_title(f"{metric} over seeds")
    fig.tight_layout()
    return fig


def loss_curves(history: list[StepRecord], terms: tuple[str, ...] | None = None):
    """Per-step loss terms of a fit's history (``FitResult.history``), log scale."""
    import matplotlib.pyplot as plt
    terms = terms or tuple(history[0].losses)
    steps = [r.step for r in history]
    fig, ax = plt.subplots(figsize=(6, 3))
    for k in terms:
        v = np.array([r.losses.get(k, np.nan) for r in history], np.float64)
        if np.nanmax(np.abs(v), initial=0) > 0:
            ax.plot(steps, np.abs(v), label=k, lw=1)
    ax.set_yscale("log")
    ax.set_xlabel("iteration")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    return fig
