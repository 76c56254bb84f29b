"""The steps at which a fit's schedules change what it optimises: where its loss curves
may jump for a reason other than the data (``schedule_events``)."""

from __future__ import annotations

from ompp.config import TrackerConfig
from ompp.fit.sampler import curriculum_window


def schedule_events(cfg: TrackerConfig, n_frames: int) -> list[tuple[int, str]]:
    """(step, what) for every step below ``cfg.train.iterations`` at which the curriculum
    brings in more frames, the long-term weight changes (``loss.longterm_schedule``), the
    long-term outlier test starts (``loss.longterm_outlier_step``) or
    the learning rates decay (every ``train.lr_step``), in step order."""
    tc, lc = cfg.train, cfg.loss
    events = []
    last = curriculum_window(0, n_frames, tc)
    for step in range(1, tc.iterations):
        now = curriculum_window(step, n_frames, tc)
        if now != last:
            events.append((step, f"frames {now[0]}-{now[1] - 1} in play"))
            last = now
    for start, weight in lc.longterm_schedule:
        if 0 < start < tc.iterations:
            events.append((start, f"long-term weight {weight:g}"))
    if 0 < lc.longterm_outlier_step < tc.iterations:
        events.append((lc.longterm_outlier_step, "long-term outliers dropped"))
    for step in range(tc.lr_step, tc.iterations, tc.lr_step):
        events.append((step, f"learning rates x{tc.lr_gamma:g}"))
    return sorted(events)
