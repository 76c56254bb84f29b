"""The fuzzer in CI: every target of ``tests/fuzz_targets.py`` (each file type ompp reads,
``--set``, the environment, resource flags, ``ompp.track``'s arguments, work-folder files,
checkpoints) under hypothesis, a fixed seed and a bounded number of examples. A failing
example (a traceback, a hang, a message of several lines, a silently wrong result) fails
the test, shrunk by hypothesis to the smallest input that shows it. The longer run:
``python benchmarks/hostile/robustness_cases.py --fuzz 2000``."""

import pytest

pytest.importorskip("hypothesis")

from tests import fuzz_targets as ft  # noqa: E402

EXAMPLES = 40
"""Examples per unit of a target's weight in CI (the benchmark runs many more)."""


def _fail_on_failure(name: str, outcome: ft.Outcome) -> None:
    assert not outcome.failed, f"{name}: {outcome.verdict}: {outcome.detail}"


@pytest.mark.parametrize("name", sorted(ft.TARGETS))
def test_fuzz_target(name, tmp_path, monkeypatch):
    monkeypatch.setenv("OMPP_PROGRESS", "off")
    _, weight = ft.TARGETS[name]
    ft.run(name, max(4, EXAMPLES * weight // 4), seed=0, root=tmp_path,
           record=_fail_on_failure)


def test_the_judge_tells_each_verdict():
    # the oracle itself: each kind of outcome is classified as such
    from ompp.common.errors import OmppInputError

    def refuse():
        raise OmppInputError("x: expected y, found z")

    def crash():
        raise KeyError("k")

    def several_lines():
        raise OmppInputError("first\nsecond")
    assert ft.judge(refuse).verdict == "refused"
    assert ft.judge(crash).verdict == "traceback"
    assert ft.judge(several_lines).verdict == "bad message"
    assert ft.judge(lambda: 3, lambda r: "wrong" if r == 3 else None).verdict == \
        "silently wrong"
    assert ft.judge(lambda: 3).verdict == "ok"
