"""The tracking function (the paper's section 3): feature grids, monotonic piecewise-linear
maps, the invertible deformation built from them, per-frame depth maps, and
``tracker.TrackerModel`` that lifts, deforms and projects. ``fast/`` holds the compiled
path of the training step, equal to the reference up to float rounding."""

_MOVED = {"TrackerModel": "ompp.model.tracker", "initial_bound": "ompp.model.tracker"}
"""Names of the former module ``ompp/model.py``, now in ``ompp.model.tracker``."""


def __getattr__(name):
    if name in _MOVED:
        import importlib
        import warnings
        from ompp.common.options import REMOVED_IN
        warnings.warn(f"ompp.model.{name} moved to {_MOVED[name]}.{name}: import it from "
                      f"there (the old name goes in {REMOVED_IN})", DeprecationWarning,
                      stacklevel=2)
        return getattr(importlib.import_module(_MOVED[name]), name)
    raise AttributeError(f"module 'ompp.model' has no attribute {name!r}")
