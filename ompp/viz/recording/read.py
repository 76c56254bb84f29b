"""Reading a recording back: what each entity holds, for the tests and the benchmarks."""

from __future__ import annotations

from pathlib import Path

from ompp.common.checks import existing_path
from ompp.common.errors import OmppInputError


def recording_summary(path: str | Path) -> dict[str, dict]:
    """Per entity path of a ``.rrd``: rows (summed over its chunks), whether static, and
    its timelines."""
    import warnings

    import rerun.chunk as chunk
    existing_path(path, "recording", "file")
    try:
        with warnings.catch_warnings():
            # a stream still open (or a viewer's byte stream) has no footer: read it whole
            warnings.simplefilter("ignore")
            reader = chunk.RrdReader(str(path))
        try:
            store = reader.store()
        except RuntimeError:
            store = reader.stream().collect()
    except (RuntimeError, OSError, ValueError) as e:   # rerun reports any damage so
        raise OmppInputError(f"recording {str(path)!r} does not read as a Rerun recording "
                             f"({str(e).split(': ', 1)[-1][:100]})") from None
    out: dict[str, dict] = {}
    for line in str(store.summary()).splitlines():
        parts = line.split(" rows=")
        if len(parts) != 2:
            continue
        rows, rest = parts[1].split(" ", 1)
        timelines = {t.strip(" '") for t in rest.split("timelines=[", 1)[1].split("]")[0]
                     .split(",") if t.strip(" '")}
        e = out.setdefault(parts[0], dict(rows=0, static=False, timelines=set()))
        e["rows"] += int(rows)
        e["static"] |= "static=True" in rest
        e["timelines"] |= timelines
    return out
