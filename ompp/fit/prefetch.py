"""The next batch drawn while the step runs.

Drawing a batch (pair choice, weighted row sampling, gathers from the memory-mapped pools)
is numpy work that releases the GIL for most of its time, and it depends on nothing the
step changes: only on the step number and the sampler's own generator. So batch k + 1 can
be drawn on the other core while step k runs, and the fit sees the very same batches in the
same order.

What a checkpoint keeps is the generator's state after the last batch the fit took, not
after the one drawn ahead, so a resumed fit draws what an uninterrupted one would have.
"""

from __future__ import annotations

from concurrent.futures import Future, ThreadPoolExecutor

from ompp.fit.sampler import RESIDUAL_KEY, Batch, CorrespondenceSampler


class PrefetchingSampler:
    """``sampler.sample(step)`` with step + 1 drawn in a background thread meanwhile, up to
    step ``end`` - 1. The same batches as the sampler alone, for steps asked in any order
    (out of order it waits for the draw ahead and rewinds the generator). Use as a context
    manager (or call ``close``) so the thread ends with the fit."""

    def __init__(self, sampler: CorrespondenceSampler, end: int):
        self.sampler = sampler
        self.end = end
        self._state = sampler.generator_state()
        self._ahead: tuple[int, Future] | None = None
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="ompp-prefetch")

    def _draw(self, step: int) -> tuple[Batch, dict]:
        batch = self.sampler.sample(step)
        return batch, self.sampler.generator_state()

    def _settle(self) -> None:
        """Wait for the draw ahead (its error too) and put the generator back to where the
        fit's last batch left it."""
        if self._ahead is not None:
            self._ahead[1].exception()
            self._ahead = None
            self.sampler.set_generator_state(self._state)

    def sample(self, step: int) -> Batch:
        if self._ahead is not None and self._ahead[0] == step:
            future = self._ahead[1]
            self._ahead = None
            batch, state = future.result()
        else:
            self._settle()
            batch, state = self._draw(step)
        self._state = state
        if step + 1 < self.end:
            self._ahead = (step + 1, self._pool.submit(self._draw, step + 1))
        return batch

    def generator_state(self) -> dict:
        """The generator's state after the last batch handed out, with the running error
        of ``train.residual_sampling`` as it is now (every step observed so far)."""
        if RESIDUAL_KEY in self._state:
            return {**self._state, RESIDUAL_KEY: self.sampler.residual.state()}
        return self._state

    def set_generator_state(self, state: dict) -> None:
        self._settle()
        self._state = state
        self.sampler.set_generator_state(state)

    def close(self) -> None:
        self._settle()
        self._pool.shutdown(wait=True)

    def __enter__(self) -> "PrefetchingSampler":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
