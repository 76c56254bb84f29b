"""ompp: track any pixel of a video through every frame by test-time optimisation (CaDeX++).

Coordinate convention, used everywhere inside the library:

- a point in an image is ``(x, y)`` in pixels of the frame it refers to, ``x`` to the right,
  ``y`` down, with the centre of the top-left pixel at ``(0, 0)`` (so pixel column ``c`` and
  row ``r`` has centre ``(c, r)``);
- a query is ``(t, x, y)`` with ``t`` the zero-based frame index;
- tracks are arrays ``(Q, T, 2)`` of ``(x, y)`` and occlusion is ``(Q, T)`` bool, True where
  the point is not visible.

Conversions to other conventions (TAP-Vid's ``(t, y, x)`` at 256x256, ``grid_sample``'s
``[-1, 1]``) happen only at the boundaries: ``ompp.evaluation.metrics`` and
``ompp.model.fast.sampling_ops``.
"""

__version__ = "0.1.0"

__all__ = ["track", "Tracks", "show", "preset", "TrackerConfig", "InputError", "FitError",
           "FitInterrupted", "__version__"]

from ompp import _moved  # noqa: E402  (imports nothing else)
from ompp.common.errors import FitError, FitInterrupted, InputError  # noqa: E402

# the one thing importing ompp does: old module paths (ompp.badja, ompp.errors, ...) stay
# importable, with a DeprecationWarning naming the new one
_moved.install()


def __getattr__(name):
    # imported on first use, so that ``import ompp`` stays light (no torch, no OpenCV)
    if name in ("track", "Tracks"):
        from ompp import api
        return getattr(api, name)
    if name == "show":
        from ompp.viz.overlay import show
        return show
    if name in ("preset", "TrackerConfig"):
        from ompp import config
        return getattr(config, name)
    raise AttributeError(f"module 'ompp' has no attribute {name!r}")


def __dir__():
    return sorted(set(__all__) | set(globals()))
