"""What each notebook's printed outputs must say (``CLAIMS``): checked on the smoke run CI
executes (``test_notebooks.py``) and on the outputs saved in the repository
(``test_notebook_save.py``), so a saved notebook cannot contradict its text."""

import re


def outputs(book: dict) -> tuple[str, int]:
    """All printed text of an executed notebook, and how many figures it shows."""
    text, figures = [], 0
    for cell in book["cells"]:
        for o in cell.get("outputs", []):
            if o.get("output_type") == "stream":
                text.append("".join(o["text"]))
            data = o.get("data", {})
            figures += "image/png" in data
            if "text/plain" in data:
                text.append("".join(data["text/plain"]))
    return "\n".join(text), figures


def numbers(pattern: str, text: str) -> list[float]:
    return [float(v) for v in re.findall(pattern, text)]


def claim_01(text, saved=False):
    # the clip has occlusions, the figure shows tracks hidden and seen again, and the
    # teaching scene has its five layers
    assert max(numbers(r"(\d+)% of points occluded", text)) > 0
    (n,) = numbers(r"(\d+) tracks hidden for \d+\+ frames and seen again", text)
    assert n > 0
    assert all(f"{name} " in text for name in ("wall", "walker", "crosser", "pillar", "dart"))


def claim_02(text, saved=False):
    # finer grids follow the known signals more closely
    e1 = numbers(r"1-D grid of\s+\d+ nodes: rms error ([\d.]+)", text)
    e2 = numbers(r"2-D grid of\s+\d+x\d+\s+nodes: rms error ([\d.]+)", text)
    assert len(e1) >= 3 and all(a > b for a, b in zip(e1, e1[1:])), e1
    assert len(e2) >= 3 and all(a > b for a, b in zip(e2, e2[1:])), e2


def claim_03(text, saved=False):
    # the coupling steps visibly bend the grid, and map back exactly
    found = re.search(r"largest displacement ([\d.]+) .*largest error ([\d.e+-]+)", text)
    moved, error = (float(v) for v in found.groups())
    assert moved > 0.2 and error < 1e-4, (moved, error)
    assert all(e < 1e-4 for e in numbers(r"max \|inverse\(f\(z\)\) - z\| = ([\d.e+-]+)", text))
    # the same canonical points sit elsewhere in another frame, and come back exactly
    (apart,) = numbers(r"the marked points lie ([\d.]+) apart", text)
    (back,) = numbers(r"frame 0 -> frame \d+ -> frame 0: largest error ([\d.e+-]+)", text)
    assert apart > 0.2 and back < 1e-4, (apart, back)


def claim_04(text, saved=False):
    # a few steps of the depth fit lower its loss and move only the patch's neighbourhood
    a, b = (float(v) for v in re.search(r"loss ([\d.]+) -> ([\d.]+) in \d+ steps", text).groups())
    (share,) = numbers(r"([\d.]+)% of frame \d+'s pixels moved", text)
    assert b < 0.5 * a and 0 < share < 40, (a, b, share)
    widths = numbers(r"deg: ([\d.]+)", text.split("width of the lifted frame")[1])
    assert widths == sorted(widths) and widths[0] < widths[-1], widths
    if "using the teaching scene" in text:
        # the exact depth explains a hidden point: the depth test and the annotation agree
        assert "hidden by the depth test: True; the annotation says hidden: True" in text


def claim_05(text, saved=False):
    # each filter removes matches (validity only with a learned depth prior's masks); the
    # background filter always finds some (the teaching scene's repeated tile); in the
    # saved run and on a real clip the sparsity and density filters do too
    line = re.search(r"matches left after each stage: ([\d >-]+)", text).group(1)
    n = [int(v) for v in line.split("->")]
    assert len(n) == 5 and all(b <= a for a, b in zip(n, n[1:])) and n[1] < n[0], n
    if saved or "using the teaching scene" not in text:
        assert n[2] < n[1] and n[4] < n[3], n
    if "using the teaching scene" in text:
        wrong = numbers(r"matches\s+\((\d+) wrong\)", text)
        assert len(wrong) == 5 and wrong[1] < wrong[0], wrong


def claim_06(text, saved=False):
    # two scored fits, both recordings listed, and a picked point answered in under 1 s
    assert re.search(r"06_fit_0\.rrd: AJ [\d.]+", text), text[-2000:]
    assert re.search(r"06_fit_1\.rrd: AJ [\d.]+", text)
    assert re.search(r"run 0 \(.*\): AJ [\d.]+; run 1 \(.*\): AJ [\d.]+", text)
    assert "2 recordings:" in text and "06_fit_1.rrd" in text.split("ompp view ")[-1]
    (took,) = numbers(r"answered in ([\d.]+) s", text)
    if saved:
        assert took < 1.0   # what the saved page says; a busy CI machine's smoke run may not


def claim_07(text, saved=False):
    assert "MEAN" in text and "std" in text
    if "using the teaching scene" in text:
        # the scores split by the teaching scene's layers
        assert re.search(r"walker\s+\d+ queries: full AJ\s+[\d.]+, chained-flow AJ", text)
        # and over every query, each once: the last group of the chart
        assert re.search(r"all queries\s+\d+ queries: full AJ", text)


CLAIMS = {f"0{k}": globals()[f"claim_0{k}"] for k in range(1, 8)}


