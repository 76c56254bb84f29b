"""The checking layer (``ompp.common.checks``): each check refuses with one line naming what
was expected and what was found, and lets good values through."""

import os

import numpy as np
import pytest

from ompp.common import checks
from ompp.common.errors import OmppInputError


def test_environment_values(monkeypatch):
    monkeypatch.setenv("OMPP_TEST_INT", "12")
    assert checks.env_int("OMPP_TEST_INT", 3, 1) == 12
    monkeypatch.setenv("OMPP_TEST_INT", "")
    assert checks.env_int("OMPP_TEST_INT", 3, 1) == 3
    for bad in ("abc", "0", "1.5"):
        monkeypatch.setenv("OMPP_TEST_INT", bad)
        with pytest.raises(OmppInputError, match=f"OMPP_TEST_INT: expected a whole number >= 1, "
                           f"found '{bad}'"):
            checks.env_int("OMPP_TEST_INT", 3, 1)
    monkeypatch.setenv("OMPP_TEST_FLAG", "Yes")
    assert checks.env_flag("OMPP_TEST_FLAG", False) is True
    monkeypatch.setenv("OMPP_TEST_FLAG", "off")
    assert checks.env_flag("OMPP_TEST_FLAG", True) is False
    monkeypatch.setenv("OMPP_TEST_FLAG", "maybe")
    with pytest.raises(OmppInputError, match="OMPP_TEST_FLAG"):
        checks.env_flag("OMPP_TEST_FLAG", True)
    monkeypatch.setenv("OMPP_TEST_CHOICE", "b")
    assert checks.env_choice("OMPP_TEST_CHOICE", "a", ("a", "b")) == "b"
    monkeypatch.setenv("OMPP_TEST_CHOICE", "c")
    with pytest.raises(OmppInputError, match=r"one of \('a', 'b'\), found 'c'"):
        checks.env_choice("OMPP_TEST_CHOICE", "a", ("a", "b"))


def test_paths_of_the_wrong_kind(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(OmppInputError, match="is a file: expected a folder"):
        checks.existing_path(tmp_path / "f", "dataset folder", "folder")
    with pytest.raises(OmppInputError, match="is a folder: expected a file"):
        checks.existing_path(tmp_path, "queries file", "file")
    with pytest.raises(OmppInputError, match=r"does not exist \(.*/f' is a file, not a folder\)"):
        checks.existing_path(tmp_path / "f" / "g.mp4", "input")
    with pytest.raises(OmppInputError, match="does not exist: expected a video"):
        checks.existing_path(tmp_path / "none", "input", expected="a video")
    with pytest.raises(OmppInputError, match="expected a path, found 7"):
        checks.existing_path(7, "tracks file")
    assert checks.existing_path(tmp_path / "f", "x", "file") == tmp_path / "f"


def test_resource_counts_are_cut_to_the_machine():
    said = []
    cores = checks.machine_cores()
    assert checks.resource_count(1, "--threads") == 1
    assert checks.resource_count(checks.OVERSUBSCRIBE * cores, "--threads") == \
        checks.OVERSUBSCRIBE * cores
    assert checks.resource_count(10 ** 6, "--threads", say=said.append) == cores
    assert len(said) == 1 and "--threads 1000000" in said[0] and "\n" not in said[0]
    for bad in (0, -2, 1.5, "x", True, None):
        with pytest.raises(OmppInputError, match="--jobs: expected a whole number >= 1"):
            checks.resource_count(bad, "--jobs")


def test_numbers_and_arrays():
    assert checks.whole_number(3.0, "n") == 3 and checks.whole_number(np.int64(4), "n") == 4
    for bad in (2.5, float("nan"), "3", True, -1):
        with pytest.raises(OmppInputError, match="n: expected a whole number"):
            checks.whole_number(bad, "n", 0)
    assert checks.real_array([[1, 2, 3]], "q").dtype == np.float64
    for bad in (np.array([1j]), np.array(["a"]), [[1, 2], [3]], np.array([object()])):
        with pytest.raises(OmppInputError, match="q: expected"):
            checks.real_array(bad, "q")


def test_memory_need_against_what_the_machine_has():
    free = checks.memory_available()
    assert free is None or free > 0
    checks.memory_need(1024, "a kilobyte")
    if free is not None:
        with pytest.raises(OmppInputError, match=r"a huge batch need about .* GiB available"):
            checks.memory_need(2 * free, "a huge batch")


def test_frame_count():
    checks.frame_count(2, "x")
    with pytest.raises(OmppInputError, match="x has 1 frame\\(s\\): tracking needs at least 2"):
        checks.frame_count(1, "x")


def test_nothing_is_read_at_import(monkeypatch):
    # a bad value in the environment fails the call that reads it, not the import
    import importlib

    from ompp.config import tiny
    from ompp.model.fast import kernels
    from ompp.run import environment
    monkeypatch.setenv(environment.NUMBA_ENV, "abc")
    importlib.reload(kernels)
    importlib.reload(environment)
    with pytest.raises(OmppInputError, match="OMPP_NUMBA"):
        environment.backend_settings(tiny())
    monkeypatch.delenv(environment.NUMBA_ENV)
    assert os.environ.get(environment.NUMBA_ENV) is None
