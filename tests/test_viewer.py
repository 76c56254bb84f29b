"""``ompp view``: a real viewer process, stopped with its command; no display and no
analytics banner explained or avoided."""

import os
import signal
import socket
import subprocess
import sys
import time

import pytest

from ompp.cli import main
from ompp.config import LogConfig
from ompp.fit.records import StepRecord
from ompp.viz.recording import Recorder

WEB_PORT = 9090   # the port Rerun's web viewer serves on by default


def recording(path):
    rec = Recorder.to_file(path, LogConfig())
    for step in range(3):
        rec.fit_step(StepRecord(step, {"total": float(step)}))
    rec.close()
    return path


def listening(port):
    with socket.socket() as s:
        s.settimeout(0.5)
        return s.connect_ex(("127.0.0.1", port)) == 0


def children(pid):
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout
    return [int(v) for v in out.split()]


def alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie has exited: read its state
    with open(f"/proc/{pid}/stat") as f:
        return f.read().split(")")[-1].split()[0] != "Z"


def test_without_a_display_view_says_to_use_web(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    rrd = recording(tmp_path / "r.rrd")
    assert main(["view", str(rrd)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"ompp view --web {rrd}" in err[0], err


@pytest.mark.parametrize("content, expected", [(b"", "is empty"),
                                               (b"PK\x03\x04 a zip", "not a Rerun recording")])
def test_view_names_a_file_that_is_no_recording(tmp_path, capsys, content, expected):
    rrd = tmp_path / "r.rrd"
    rrd.write_bytes(content)
    assert main(["view", "--web", str(rrd)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and expected in err[0] and str(rrd) in err[0], err


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_stopping_view_web_stops_the_server_it_started_and_shows_no_banner(tmp_path):
    if listening(WEB_PORT):
        pytest.skip(f"port {WEB_PORT} is taken by another process")
    rrd = recording(tmp_path / "r.rrd")
    env = dict(os.environ, HOME=str(tmp_path / "home"), XDG_CONFIG_HOME=str(tmp_path / "cfg"),
               XDG_CACHE_HOME=str(tmp_path / "cache"))
    log = open(tmp_path / "view.log", "w")
    p = subprocess.Popen([sys.executable, "-m", "ompp.cli", "view", "--web", str(rrd)],
                         env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        deadline = time.time() + 60
        while not listening(WEB_PORT) and time.time() < deadline and p.poll() is None:
            time.sleep(0.5)
        assert listening(WEB_PORT), (tmp_path / "view.log").read_text()
        viewers = children(p.pid)
        assert viewers
        p.send_signal(signal.SIGTERM)
        assert p.wait(timeout=20) == 130
        deadline = time.time() + 10
        while any(alive(v) for v in viewers) and time.time() < deadline:
            time.sleep(0.2)
        assert not any(alive(v) for v in viewers), "the viewer outlived ompp view"
        assert not listening(WEB_PORT)
    finally:
        if p.poll() is None:
            p.kill()
        for v in children(p.pid):
            os.kill(v, signal.SIGKILL)
        log.close()
    text = (tmp_path / "view.log").read_text()
    assert "viewer stopped" in text
    assert "Welcome to Rerun" not in text and "anonymous usage data" not in text, text


@pytest.mark.parametrize("content, expected", [(b"", "does not read as a Rerun recording"),
                                               (b"RRF2" + b"garbage" * 20, "does not read"),
                                               (None, "does not exist")])
def test_reading_back_a_damaged_recording_is_one_error(tmp_path, content, expected):
    from ompp.common.errors import OmppInputError
    from ompp.viz.recording import recording_summary
    rrd = tmp_path / "r.rrd"
    if content is not None:
        rrd.write_bytes(content)
    with pytest.raises(OmppInputError, match=expected):
        recording_summary(rrd)
    good = recording(tmp_path / "good.rrd")   # a whole one still reads
    assert recording_summary(good)
