"""Modules that moved, under their old import paths: ``import ompp.badja`` still gives
``ompp.evaluation.badja`` (the same module object), with a ``DeprecationWarning`` naming the
new path. Every path here was once in the README's module table, and code written against
it keeps working (``tests/test_public_names.py`` holds the list).

``ompp/__init__.py`` puts ``FINDER`` on ``sys.meta_path``, the one thing importing ompp
does: it answers only for the names below, imports nothing until one of them is
imported, and leaves every other import to the usual finders.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import warnings

MOVED: dict[str, str] = {
    "ompp._numba_kernels": "ompp.model.fast._numba_kernels",
    "ompp.badja": "ompp.evaluation.badja",
    "ompp.baseline": "ompp.evaluation.baseline",
    "ompp.bijections": "ompp.model.bijections",
    "ompp.camera": "ompp.common.camera",
    "ompp.checkpoint": "ompp.fit.checkpoint",
    "ompp.datasets": "ompp.evaluation.datasets",
    "ompp.depth_maps": "ompp.model.depth_maps",
    "ompp.device": "ompp.common.device",
    "ompp.divergence": "ompp.fit.divergence",
    "ompp.downloads": "ompp.evaluation.downloads",
    "ompp.errors": "ompp.common.errors",
    "ompp.evaluate": "ompp.evaluation.evaluate",
    "ompp.fused_ops": "ompp.model.fast.fused_ops",
    "ompp.grids": "ompp.model.grids",
    "ompp.inference": "ompp.tracking.inference",
    "ompp.jobs": "ompp.run.jobs",
    "ompp.kernels": "ompp.model.fast.kernels",
    "ompp.losses": "ompp.fit.losses",
    "ompp.metrics": "ompp.evaluation.metrics",
    "ompp.notebook_run": "ompp.viz.notebook_run",
    "ompp.outputs": "ompp.common.outputs",
    "ompp.overlay": "ompp.viz.overlay",
    "ompp.piecewise": "ompp.model.piecewise",
    "ompp.pipeline": "ompp.run.pipeline",
    "ompp.plots": "ompp.viz.plots",
    "ompp.progress": "ompp.common.progress",
    "ompp.queries": "ompp.tracking.queries",
    "ompp.records": "ompp.fit.records",
    "ompp.rerun_log": "ompp.viz.recording",
    "ompp.sampler": "ompp.fit.sampler",
    "ompp.sampling_ops": "ompp.model.fast.sampling_ops",
    "ompp.supervision": "ompp.fit.supervision",
    "ompp.tapvid_pickle": "ompp.evaluation.tapvid_pickle",
    "ompp.training": "ompp.fit.training",
    "ompp.units": "ompp.common.units",
    "ompp.viz.rerun_log": "ompp.viz.recording",
    "ompp.widgets": "ompp.viz.widgets",
    "ompp.workdir": "ompp.run.workdir",
}
"""old import path -> where the module lives now."""


class _MovedFinder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Finds the old paths of ``MOVED`` and loads each as its new module."""

    def find_spec(self, name, path=None, target=None):
        if name not in MOVED:
            return None
        return importlib.util.spec_from_loader(name, self)

    def create_module(self, spec):
        new = MOVED[spec.name]
        from ompp.common.options import REMOVED_IN
        warnings.warn(f"{spec.name} moved to {new}: import it from there (the old path "
                      f"goes in {REMOVED_IN})", DeprecationWarning, stacklevel=2)
        return importlib.import_module(new)

    def exec_module(self, module) -> None:
        """The new module is already executed: nothing to run."""


FINDER = _MovedFinder()


def install() -> None:
    """Put ``FINDER`` on ``sys.meta_path`` once."""
    import sys
    if not any(isinstance(f, _MovedFinder) for f in sys.meta_path):
        sys.meta_path.append(FINDER)
