"""``TrackerConfig``: every section of a run in one frozen object, its text form and its
fingerprint."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field

from data_prep.config import (PrepConfig)
from data_prep.ranges import (describe)
from ompp.config.camera import CameraConfig, DepthConfig
from ompp.config.inference import InferenceConfig
from ompp.config.log import LogConfig
from ompp.config.loss import LossConfig
from ompp.config.model import DeformConfig, GridConfig
from ompp.config.train import TrainConfig


@dataclass(frozen=True)
class TrackerConfig:
    """Everything that defines a run."""

    name: str = "custom"
    prep: PrepConfig = field(default_factory=PrepConfig)
    grids: GridConfig = field(default_factory=GridConfig)
    deform: DeformConfig = field(default_factory=DeformConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    depth: DepthConfig = field(default_factory=DepthConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    inference: InferenceConfig = field(default_factory=InferenceConfig)
    log: LogConfig = field(default_factory=LogConfig)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def as_text(self, ranges: bool = False) -> str:
        """Every field as a line ``section.field = value`` (the form ``--set`` takes), the
        preset's name first: what a recording stores to say how it was made. ``ranges``:
        each line ends with its valid values as a comment (``ompp settings``)."""
        def lines(obj, prefix: str):
            for f in dataclasses.fields(obj):
                value = getattr(obj, f.name)
                if dataclasses.is_dataclass(value):
                    yield from lines(value, f"{prefix}{f.name}.")
                elif prefix:
                    valid = describe(type(obj), f.name) if ranges else ""
                    line = f"{prefix}{f.name} = {value!r}"
                    yield f"{line:<48}  # {valid}" if valid else line

        return "\n".join([f"# preset {self.name}", *lines(self, "")]) + "\n"

    def fingerprint(self, *parts: str, leave_out: dict[str, tuple[str, ...]] | None = None
                    ) -> str:
        """Short hash of the named sub-configs (all when none): keys the on-disk caches.
        ``leave_out`` names fields of sub-configs that do not count (``{"deform":
        ("kernels",)}``): the hash is the one a config without those fields had."""
        d = self.to_dict()
        if parts:
            d = {p: d[p] for p in parts}
        for part, names in (leave_out or {}).items():
            d[part] = {k: v for k, v in d[part].items() if k not in names}
        blob = json.dumps(d, sort_keys=True, default=str).encode()
        return hashlib.sha1(blob).hexdigest()[:12]
