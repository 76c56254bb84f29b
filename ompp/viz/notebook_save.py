"""A notebook saved with the outputs of a real run, so that a reader of the repository's
web page sees its figures without running it.

What is kept: figures (recompressed, at most ``MAX_WIDTH_PX`` wide) and printed results;
a progress bar as its last state only. What is left out, with a one-line note in its
place: interactive widgets, which need a running kernel; the first live Rerun viewer may
be replaced by a still of the web viewer on the same recording. The notebook's metadata
records a hash of its code cells (``CODE_HASH_KEY``), so a test can tell when the code
changed but the saved outputs did not.
"""

from __future__ import annotations

import base64
import hashlib
import json
import re

CODE_HASH_KEY = "code_hash"
METADATA = "ompp"
"""``book.metadata[METADATA]`` holds the code hash and how the outputs were made."""
MAX_WIDTH_PX = 1100
"""Figures wider than this are scaled down: a page shows them no wider."""
BUDGET_BYTES = 1_500_000
"""The most a saved notebook may weigh: the repository stays small."""
JPEG_QUALITY = 80
JPEG_GAIN = 0.6
"""A figure is stored as JPEG only where that is under this share of its best PNG (photos
and depth maps, not line plots, whose edges JPEG blurs)."""
WIDGET = "application/vnd.jupyter.widget-view+json"
VIEWER_NOTE = ("[the live Rerun viewer shows here when the notebook runs; the same "
               "recording opens with `ompp view`]")
STILL_NOTE = ("[the live Rerun viewer shows here when the notebook runs; below, a still of "
              "it on {recording} at the end of the run (`ompp view` opens it)]")
CONTROLS_NOTE = "[interactive controls show here when the notebook runs]"
NOISE = re.compile(r"^(Starting asset server|Loading assets into memory|Serving rerun notebook "
                   r"assets at )")
"""Lines of the live viewer's local asset server: an address that means nothing on a page."""
PROGRESS = re.compile(r"^\s*\S.*\|[^|]*\|\s*\d+/\d+")
"""A tqdm text bar's line: ``fit:  40%|####      | 240/600 [...]``."""


def code_hash(book: dict) -> str:
    """SHA-256 of the notebook's code cells' sources, in order (outputs, counts and
    markdown do not count)."""
    sources = ["".join(c["source"]) if isinstance(c["source"], list) else c["source"]
               for c in book["cells"] if c["cell_type"] == "code"]
    return hashlib.sha256(json.dumps(sources).encode()).hexdigest()


def saved_hash(book: dict) -> str | None:
    """The code hash recorded when the outputs were saved (None: never saved)."""
    return book.get("metadata", {}).get(METADATA, {}).get(CODE_HASH_KEY)


def outputs_current(book: dict) -> bool:
    """Whether the saved outputs were made from the code the notebook holds now."""
    return saved_hash(book) == code_hash(book)


def _last_state(text: str) -> str:
    """Stream text as a terminal leaves it: each line's text after its last carriage
    return, and of consecutive progress-bar lines of one bar only the last."""
    lines = [line.rsplit("\r", 1)[-1] for line in text.split("\n")]
    out: list[str] = []
    for line in lines:
        if NOISE.match(line):
            continue
        if out and PROGRESS.match(line) and PROGRESS.match(out[-1]) and \
                line.split(":", 1)[0] == out[-1].split(":", 1)[0]:
            out[-1] = line
        else:
            out.append(line)
    return "\n".join(out)


def _image(png_b64: str) -> tuple[str, str]:
    """(mime type, base64) of a figure recompressed: scaled to ``MAX_WIDTH_PX``, the
    smaller of PNG at full compression and, where much smaller, JPEG."""
    import cv2
    import numpy as np
    raw = base64.b64decode(png_b64)
    img = cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None:
        return "image/png", png_b64
    if img.ndim == 3 and img.shape[2] == 4:
        alpha = img[..., 3:4].astype(np.float32) / 255.0
        img = (img[..., :3] * alpha + 255 * (1 - alpha)).astype(np.uint8)
    resized = img.shape[1] > MAX_WIDTH_PX
    if resized:
        h = round(img.shape[0] * MAX_WIDTH_PX / img.shape[1])
        img = cv2.resize(img, (MAX_WIDTH_PX, h), interpolation=cv2.INTER_AREA)
    best = cv2.imencode(".png", img, [cv2.IMWRITE_PNG_COMPRESSION, 9])[1].tobytes()
    if not resized and len(raw) < len(best):
        best = raw
    jpg = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])[1].tobytes()
    if len(jpg) < JPEG_GAIN * len(best):
        return "image/jpeg", base64.b64encode(jpg).decode("ascii")
    return "image/png", base64.b64encode(best).decode("ascii")


def _note(text: str) -> dict:
    return {"output_type": "stream", "name": "stdout", "text": text + "\n"}


def _renamed(text: str, paths: dict[str, str]) -> str:
    for old, new in paths.items():
        text = text.replace(old, new)
    return text


def _still(png: bytes, recording: str) -> list[dict]:
    """The outputs that stand for the live viewer: a still of it and what it shows."""
    mime, b64 = _image(base64.b64encode(png).decode("ascii"))
    return [_note(STILL_NOTE.format(recording=recording)),
            {"output_type": "display_data", "metadata": {},
             "data": {mime: b64, "text/plain": "<the viewer, a still>"}}]


RECORDING = re.compile(r"[\w.-]+\.rrd")


def _is_viewer(o: dict) -> bool:
    data = o.get("data", {})
    plain = "".join(data.get("text/plain", ""))
    return WIDGET in data and ("Viewer" in plain or "rerun" in plain.lower())


def first_viewer_recording(book: dict) -> str | None:
    """The file name of the recording the first cell with a live viewer prints (where the
    still that replaces that viewer should come from), or None where it prints none."""
    for cell in book["cells"]:
        outs = cell.get("outputs", []) if cell["cell_type"] == "code" else []
        if any(_is_viewer(o) for o in outs):
            for o in outs:
                text = o.get("text", "") if o.get("output_type") == "stream" else \
                    o.get("data", {}).get("text/plain", "")
                found = RECORDING.findall("".join(text))
                if found:
                    return found[0]
            return None
    return None


def tidy_outputs(book: dict, paths: dict[str, str] | None = None,
                 still: tuple[bytes, str] | None = None) -> dict:
    """The notebook (nbformat 4, as a dict) with its outputs made fit to save: streams as
    their last state, widgets replaced by a note, figures recompressed, and each folder
    of ``paths`` in printed text named as its value (the run's temporary folders as the
    ones a reader's run would use), stderr saved as stdout; its metadata records the code
    hash. ``still``: a PNG
    of the viewer on the notebook's recording and that recording's name, shown in place
    of the first live viewer. Changes ``book`` and returns it."""
    paths = dict(sorted((paths or {}).items(), key=lambda kv: -len(kv[0])))
    # the widgets' state renders nowhere without a kernel, and each cell's run times
    # would change every line of the file on every save
    book.get("metadata", {}).pop("widgets", None)
    for cell in book["cells"]:
        cell.get("metadata", {}).pop("execution", None)
        if cell["cell_type"] != "code":
            continue
        kept = []
        for o in cell.get("outputs", []):
            kind = o.get("output_type")
            if kind == "stream":
                text = "".join(o["text"]) if isinstance(o["text"], list) else o["text"]
                # a page draws stderr in a pink box that reads as an error; what a saved
                # run printed there is progress and the library's log lines
                o = dict(o, name="stdout", text=_renamed(_last_state(text), paths))
                if kept and kept[-1].get("output_type") == "stream" and \
                        kept[-1]["name"] == o["name"]:
                    kept[-1]["text"] = _last_state(kept[-1]["text"] + o["text"])
                    continue
            elif kind in ("display_data", "execute_result"):
                data = dict(o.get("data", {}))
                if "text/plain" in data:
                    data["text/plain"] = _renamed("".join(data["text/plain"]), paths)
                    o = dict(o, data=data)
                if WIDGET in data:
                    viewer = _is_viewer(o)
                    if viewer and still is not None:
                        kept.extend(_still(*still))
                        still = None
                        continue
                    note = VIEWER_NOTE if viewer else CONTROLS_NOTE
                    if not any(k.get("text") == note + "\n" for k in kept):
                        kept.append(_note(note))
                    continue
                if "image/png" in data:
                    mime, b64 = _image("".join(data.pop("image/png")))
                    data[mime] = b64
                    # the figure's size as drawn: its recorded size is that of the original
                    o = dict(o, data=data, metadata={k: v for k, v in o.get(
                        "metadata", {}).items() if not k.startswith("image/")})
            kept.append(o)
        cell["outputs"] = [o for o in kept if o.get("output_type") != "stream" or o["text"]]
    book.setdefault("metadata", {}).setdefault(METADATA, {})[CODE_HASH_KEY] = code_hash(book)
    return book


def figure_count(book: dict) -> int:
    """How many figures the saved outputs show."""
    return sum(any(k.startswith("image/") for k in o.get("data", {}))
               for c in book["cells"] for o in c.get("outputs", []))
