"""Typed results (LossTerms, Timings, Scores) refuse what they cannot hold, and the import
paths users and notebooks know keep working after the move into sub-packages."""

import math
import subprocess
import sys

import numpy as np
import pytest
import torch

from ompp.evaluation.evaluate import format_table
from ompp.evaluation.scores import COLUMNS, HEADLINE, Scores
from ompp.fit.objective import LossTerms
from ompp.run.pipeline import Timings


def test_scores_round_trip_and_refusals():
    flat = {"AJ": 50.0, "delta_avg": 60.0, "OA": 80.0, "TC": 1.5, "AJ_reid": float("nan"),
            "n_reid": 0.0, "delta_4": 70.0}
    s = Scores.from_dict(flat)
    assert s.AJ == 50.0 and s.detail == {"n_reid": 0.0, "delta_4": 70.0}
    back = s.as_dict()
    assert back.keys() == flat.keys() and math.isnan(back["AJ_reid"])
    assert all(back[k] == v for k, v in flat.items() if k != "AJ_reid")
    assert s.headline() == {"AJ": 50.0, "delta_avg": 60.0, "OA": 80.0, "TC": 1.5}
    assert s.get("delta_4") == 70.0 and s.get("delta_seg") is None
    assert s.get("delta_seg", 0.0) == 0.0
    t = s.with_values(seconds=3.0, fit_seconds=2.0)
    assert t.seconds == 3.0 and t.detail["fit_seconds"] == 2.0 and s.seconds is None
    with pytest.raises(ValueError, match="AJ: expected a number, found 'high'"):
        Scores(delta_avg=1.0, AJ="high")
    with pytest.raises(ValueError, match="finite number or NaN"):
        Scores(delta_avg=float("inf"))
    with pytest.raises(ValueError, match="other names than the fields"):
        Scores(delta_avg=1.0, detail={"AJ": 3.0})
    with pytest.raises(AttributeError):
        s.AJ = 3.0   # frozen


def test_the_table_by_hand():
    rows = {"a": {"ompp": Scores(delta_avg=60.0, AJ=40.0, AJ_reid=float("nan"), seconds=10.0)},
            "b": {"ompp": Scores(delta_avg=80.0, AJ=50.0, AJ_reid=30.0, seconds=20.0)}}
    lines = format_table(rows).splitlines()
    assert lines[0].split() == ["video", "method", "AJ", "delta_avg", "AJ_reid", "seconds"]
    assert lines[1].split() == ["a", "ompp", "40.00", "60.00", "-", "10.00"]
    # the mean of AJ_reid is over the videos that have one
    assert lines[3].split() == ["MEAN", "ompp", "45.00", "70.00", "30.00", "15.00"]
    assert COLUMNS[:4] == HEADLINE


def test_timings_and_loss_terms():
    t = Timings(prep=1.0, fit=2.5, track=0.5)
    assert t.total == 4.0 and t.as_dict() == dict(prep=1.0, fit=2.5, track=0.5, total=4.0)
    with pytest.raises(ValueError, match="Timings.fit: expected seconds >= 0, found -1"):
        Timings(prep=1.0, fit=-1.0, track=0.0)
    one = torch.tensor(1.0)
    terms = LossTerms(total=torch.tensor(3.0), pixel=one, pixel_flow=torch.tensor(2.0),
                      depth=torch.tensor(0.5))
    assert list(terms.as_floats()) == ["pixel", "pixel_flow", "depth", "total"]
    assert terms.as_floats()["total"] == 3.0
    with pytest.raises(ValueError, match="LossTerms.pixel: expected a 0-d tensor"):
        LossTerms(total=one, pixel=torch.ones(3), pixel_flow=one)
    with pytest.raises(ValueError, match="LossTerms.total: expected a 0-d tensor, found None"):
        LossTerms(total=None, pixel=one, pixel_flow=one)


def test_old_import_paths_keep_working():
    """``ompp.track``, ``ompp.Tracks`` and ``ompp.config`` (what the README, notebooks and
    users' scripts use) in a fresh interpreter, with ``import ompp`` kept light."""
    code = ("import sys, ompp\n"
            "light = 'torch' not in sys.modules\n"
            "from ompp import config\n"
            "from ompp.api import Tracks as T2\n"
            "import ompp.config as c2\n"
            "assert callable(ompp.track) and ompp.Tracks is T2 and c2 is config\n"
            "assert config.preset('tiny').name == 'tiny' and ompp.preset('cpu').name == 'cpu'\n"
            "assert callable(ompp.show)\n"
            "print('light' if light else 'heavy')\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "light"
    tracks = np.zeros((2, 3, 2), np.float32)
    from ompp import Tracks
    assert Tracks(tracks, np.zeros((2, 3), bool), np.zeros((2, 3))).tracks.shape == (2, 3, 2)
