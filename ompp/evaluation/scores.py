"""``Scores``: what one method scored on one video, and the names of the metrics, written
once for the table, the logs, the recordings and the benchmarks."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Mapping

HEADLINE = ("AJ", "delta_avg", "OA", "TC")
"""The TAP-Vid metrics a run reports first (log lines, recordings, the demo): average
Jaccard, the position accuracy delta_avg, occlusion accuracy and temporal coherence."""

SUMMARY = ("AJ", "delta_avg", "OA", "delta_seg")
"""The metrics of ``ompp eval``'s line per video, those a row has: the first three of a
TAP-Vid-style clip, delta_avg and delta_seg of a BADJA-style one."""

COLUMNS = HEADLINE + ("AJ_reid", "delta_seg", "seconds")
"""The eval table's columns, those that some row has: TAP-Vid folders give AJ ... AJ_reid
(AJ on points back from an occlusion), BADJA folders delta_seg and delta_avg."""


@dataclass(frozen=True)
class Scores:
    """One method's scores on one video, in percent (TC in pixels, ``seconds`` in
    seconds): ``delta_avg`` always; ``AJ``, ``OA``, ``TC`` and ``AJ_reid`` on TAP-Vid-style
    clips (``AJ_reid`` NaN where no point comes back from an occlusion), ``delta_seg`` on
    BADJA-style ones; None where a metric does not apply. ``detail`` holds the rest by
    name (``delta_4``, ``jaccard_4``, ``n_reid``, ``fit_seconds``, ...)."""

    delta_avg: float
    AJ: float | None = None
    OA: float | None = None
    TC: float | None = None
    AJ_reid: float | None = None
    delta_seg: float | None = None
    seconds: float | None = None
    detail: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self):
        for name in _METRIC_FIELDS:
            v = getattr(self, name)
            if v is not None or name == "delta_avg":
                object.__setattr__(self, name, _number(name, v))
        clash = sorted(set(self.detail) & set(_METRIC_FIELDS))
        if clash:
            raise ValueError(f"Scores.detail: expected other names than the fields, found "
                             f"{clash}")
        object.__setattr__(self, "detail", {k: _number(f"detail[{k!r}]", x)
                                            for k, x in self.detail.items()})

    @classmethod
    def from_dict(cls, values: Mapping[str, float]) -> "Scores":
        """Scores from a flat {metric: value} (``tapvid_metrics``' or ``as_dict``'s)."""
        return cls(**{k: v for k, v in values.items() if k in _METRIC_FIELDS},
                   detail={k: v for k, v in values.items() if k not in _METRIC_FIELDS})

    def get(self, name: str, default: float | None = None) -> float | None:
        """The metric ``name``: a field or a ``detail`` entry; ``default`` where this row
        has none."""
        if name in self.detail:
            return self.detail[name]
        v = getattr(self, name) if name in _METRIC_FIELDS else None
        return default if v is None else v

    def headline(self) -> dict[str, float]:
        """{``HEADLINE`` metric: value} for the metrics this row has."""
        return {k: getattr(self, k) for k in HEADLINE if getattr(self, k) is not None}

    def with_values(self, **values: float) -> "Scores":
        """A copy with ``values`` set: fields by name, other names into ``detail``."""
        detail = dict(self.detail, **{k: v for k, v in values.items()
                                      if k not in _METRIC_FIELDS})
        return replace(self, detail=detail,
                       **{k: v for k, v in values.items() if k in _METRIC_FIELDS})

    def as_dict(self) -> dict[str, float]:
        """Every metric as a flat {name: value} (the eval JSON's layout)."""
        out = {k: getattr(self, k) for k in _METRIC_FIELDS if getattr(self, k) is not None}
        return {**out, **self.detail}


_METRIC_FIELDS = tuple(f.name for f in fields(Scores) if f.name != "detail")


def _number(name: str, v) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        raise ValueError(f"Scores.{name}: expected a number, found {v!r}") from None
    if math.isinf(x):
        raise ValueError(f"Scores.{name}: expected a finite number or NaN, found {x}")
    return x
