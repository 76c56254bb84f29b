"""Evaluating named config variants (the evaluation notebook's ablations and seeds)."""


import numpy as np
import pytest

from ompp.common.errors import OmppInputError
from ompp.config import with_ablation
from ompp.config import with_seed
from ompp.common.options import RunOptions
from ompp.evaluation.evaluate import evaluate_variants, evaluate_video, summarise
from ompp.evaluation.options import EvalOptions


@pytest.fixture(scope="module")
def dataset(small_video, tmp_path_factory):
    root = tmp_path_factory.mktemp("data")
    small_video.save(root / "synth")
    return root / "synth"


def test_variants_share_prepared_inputs_and_score_like_single_runs(dataset, small_cfg,
                                                                   tmp_path):
    variants = {"full": small_cfg, "seed 7": with_seed(small_cfg, 7),
                "no-longterm": with_ablation(small_cfg, "no-longterm")}
    res = evaluate_variants([dataset], variants, tmp_path / "a", "strided",
                            EvalOptions(run=RunOptions(log=lambda m: None)))
    assert list(res) == ["synth"]
    assert list(res["synth"]) == ["full", "seed 7", "no-longterm", "chained-flow"]
    # one prepared scene per distinct preparation: full and its seed share one
    scenes = sorted(p.parent.name for p in (tmp_path / "a" / "synth").glob("*/scene"))
    assert len(scenes) == 2
    single = evaluate_video(dataset, small_cfg, "strided", tmp_path / "single",
                            EvalOptions(run=RunOptions(log=lambda m: None)))
    assert res["synth"]["full"].AJ == single["ompp"].AJ
    assert res["synth"]["chained-flow"].AJ == single["chained-flow"].AJ
    assert res["synth"]["seed 7"].AJ != res["synth"]["full"].AJ
    # two worker processes give the same numbers
    res2 = evaluate_variants([dataset], variants, tmp_path / "b", "strided",
                             EvalOptions(workers=2, run=RunOptions(log=lambda m: None)))
    for v in variants:
        assert res2["synth"][v].AJ == res["synth"][v].AJ, v


def test_spread_by_hand_and_bad_arguments(dataset, small_cfg, tmp_path):
    s = summarise([1.0, 3.0, 2.0, 6.0])
    assert s == dict(min=1.0, max=6.0, mean=3.0, std=pytest.approx(np.sqrt(3.5)))
    with pytest.raises(OmppInputError, match="at least one value"):
        summarise([])
    with pytest.raises(OmppInputError, match="workers: expected a whole number >= 1, found 0"):
        evaluate_variants([dataset], {"full": small_cfg}, tmp_path, "strided",
                          EvalOptions(workers=0))


def test_the_keywords_of_earlier_releases_still_score_the_same(dataset, small_cfg, tmp_path):
    new = evaluate_video(dataset, small_cfg, "strided", tmp_path / "new",
                         EvalOptions(baseline=False, run=RunOptions(log=lambda m: None)))
    with pytest.warns(DeprecationWarning, match="EvalOptions"):
        old = evaluate_video(dataset, small_cfg, "strided", tmp_path / "old",
                             log=lambda m: None, baseline=False)
    assert old["ompp"].AJ == new["ompp"].AJ and "chained-flow" not in old
    with pytest.raises(TypeError, match="unexpected keyword arguments \\['bogus'\\]"):
        evaluate_video(dataset, small_cfg, "strided", tmp_path, bogus=1)
    with pytest.raises(TypeError, match="expected options=EvalOptions"):
        evaluate_video(dataset, small_cfg, "strided", tmp_path, "cpu")
