"""The environment variables that choose the model's code, read once at the start of a run
and turned into the config fields they stand for, so that the config a fit runs is the one
its log, its recording and its fingerprint show, and nothing below reads the environment."""

from __future__ import annotations

from typing import Callable

from ompp.common.checks import env_flag
from ompp.config import TrackerConfig, with_fields

NUMBA_ENV = "OMPP_NUMBA"
"""0 (or false, no, off): the fast path's operations as torch operations even where numba is
installed (``deform.kernels="torch"``)."""

BLOCK_ENV = "OMPP_BLOCK_KERNEL"
"""1 (or true, yes, on): each coupling block in one compiled pass
(``deform.block_kernel=True``)."""


def backend_settings(cfg: TrackerConfig, log: Callable[[str], None] = lambda s: None
                     ) -> TrackerConfig:
    """``cfg`` with ``OMPP_NUMBA`` and ``OMPP_BLOCK_KERNEL`` applied where they are set (a
    value that is not one of the flag words is refused with ``OmppInputError``); each field
    they change is logged as the ``[config]`` lines of ``--set`` are."""
    changes = {}
    if not env_flag(NUMBA_ENV, True) and cfg.deform.kernels != "torch":
        changes["deform.kernels"] = ("torch", NUMBA_ENV)
    if env_flag(BLOCK_ENV, False) and not cfg.deform.block_kernel:
        changes["deform.block_kernel"] = (True, BLOCK_ENV)
    for name, (value, env) in changes.items():
        log(f"[config] {name}={value} (from {env})")
    return with_fields(cfg, {k: v for k, (v, _) in changes.items()}) if changes else cfg
