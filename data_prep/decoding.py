"""What the image and video decoders say while they decode.

libjpeg, libpng and FFmpeg report damage ("Corrupt JPEG data: premature end of data
segment", "[mjpeg @ 0x..] error y=0 x=0") by writing to the process's standard error and
still return pixels, grey or smeared where the data was bad. OpenCV passes those pixels on
without a flag, so a damaged frame would be fitted as if it were whole. ``DecoderLog``
captures file descriptor 2 while a frame decodes, so that each frame's report can be
turned into an error or a warning that names the frame.
"""

from __future__ import annotations

import contextlib
import os
import re
import sys
import tempfile


class DecoderWarning(UserWarning):
    """A video decoded, but its decoder reported damage in some frames (named)."""


class DecoderLog:
    """Inside ``with DecoderLog() as log``, what C code writes to file descriptor 2 goes
    to a temporary file; ``log.take()`` returns what was written since the last call.
    Where descriptor 2 cannot be redirected (closed, say), nothing is captured and
    ``take`` returns ""."""

    def __init__(self):
        self._saved: int | None = None
        self._file = None
        self._read = 0

    def __enter__(self) -> "DecoderLog":
        with contextlib.suppress(AttributeError, ValueError, OSError):
            sys.stderr.flush()   # Python's own buffered text stays out of the capture
        try:
            self._saved = os.dup(2)
        except OSError:
            return self
        self._file = tempfile.TemporaryFile()
        os.dup2(self._file.fileno(), 2)
        return self

    def take(self) -> str:
        if self._file is None:
            return ""
        self._file.seek(self._read)
        data = self._file.read()
        self._read += len(data)
        return data.decode("utf-8", errors="replace").strip()

    def __exit__(self, *exc) -> None:
        if self._saved is not None:
            os.dup2(self._saved, 2)
            os.close(self._saved)
        if self._file is not None:
            self._file.close()


def summary(reports: dict[int, str], limit: int = 3) -> str:
    """A one-line account of ``reports`` ({frame index: decoder text}): the frames
    (zero-based), and the first report's first line."""
    frames = sorted(reports)
    shown = ", ".join(str(f) for f in frames[:limit]) + (
        f" and {len(frames) - limit} more" if len(frames) > limit else "")
    # FFmpeg names its decoder with an address ("[mjpeg @ 0x55d1...]"): left out, so that
    # the same damage read twice gives the same words (and Python shows the warning once)
    first = re.sub(r" @ 0x[0-9a-fA-F]+", "", reports[frames[0]].splitlines()[0])[:100]
    return f"frame(s) {shown} ({first!r})"
