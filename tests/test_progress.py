import pytest

from ompp.common.progress import Progress, progress_mode


def test_lines_come_once_per_tenth_with_rate_and_time_left():
    lines = []
    with progress_mode("lines"), Progress(50, "fit", lines.append, "step") as bar:
        for _ in range(50):
            bar.update(1, loss=0.5)
    assert len(lines) == 10, lines
    assert lines[0].startswith("[fit] step 5/50  loss 0.500  (") and "step/s" in lines[0]
    assert all("s left" in m for m in lines[:-1]) and "s left" not in lines[-1]


def test_a_resumed_task_counts_from_where_it_was():
    lines = []
    with progress_mode("lines"), Progress(10, "fit", lines.append, "step", start=6) as bar:
        for _ in range(4):
            bar.update(1)
    assert lines[0].startswith("[fit] step 7/10") and lines[-1].startswith("[fit] step 10/10")


def test_bars_go_to_stderr_and_not_to_the_log(capsys):
    lines = []
    with progress_mode("bar"), Progress(20, "track", lines.append, "queries") as bar:
        for _ in range(20):
            bar.update(1)
    assert lines == []
    err = capsys.readouterr().err
    assert "track" in err and "20/20" in err


def test_off_shows_nothing(capsys):
    lines = []
    with progress_mode("off"), Progress(20, "fit", lines.append) as bar:
        bar.update(20)
    assert lines == [] and capsys.readouterr().err == ""


def test_unknown_modes_are_refused(monkeypatch):
    with pytest.raises(ValueError, match="expected one of"):
        with progress_mode("fancy"):
            pass
    monkeypatch.setenv("OMPP_PROGRESS", "loud")
    with pytest.raises(ValueError, match="OMPP_PROGRESS"):
        Progress(3, "fit", print)


def test_a_stage_without_tenths_writes_one_line_when_it_ends():
    lines = []
    with progress_mode("lines"), Progress(30, "prep", lines.append, "flow pairs",
                                          tenths=False) as bar:
        for _ in range(30):
            bar.update(1)
    assert len(lines) == 1 and lines[0].startswith("[prep] flow pairs 30/30")


@pytest.mark.parametrize("total", [7, 24, 32, 123])
def test_a_log_gets_at_most_ten_lines_whatever_the_count(total):
    lines = []
    with progress_mode("lines"), Progress(total, "prep", lines.append, "frames") as bar:
        for _ in range(total):
            bar.update(1)
    assert len(lines) == min(10, total), lines
    assert lines[-1].startswith(f"[prep] frames {total}/{total}")


def test_a_bar_stays_visible_on_a_terminal_that_reports_no_width(tmp_path):
    import os
    import pty
    import subprocess
    import sys
    master, slave = pty.openpty()      # a new pseudo-terminal reports 0 columns
    assert os.get_terminal_size(slave).columns == 0
    code = ("from ompp.common.progress import Progress\n"
            "with Progress(20, 'fit', print, 'step') as bar:\n"
            "    for _ in range(20): bar.update(1)\n")
    env = {k: v for k, v in os.environ.items() if k not in ("COLUMNS", "OMPP_PROGRESS")}
    p = subprocess.Popen([sys.executable, "-c", code], stderr=slave, stdout=subprocess.DEVNULL,
                         env=env)
    os.close(slave)
    out = b""
    while True:
        try:
            chunk = os.read(master, 4096)
        except OSError:
            break
        if not chunk:
            break
        out += chunk
    p.wait()
    text = out.decode(errors="replace")
    last = text.replace("\r", "\n").strip().splitlines()[-1]
    assert "20/20" in last and "█" in last and len(last) >= 60, repr(text[-300:])
