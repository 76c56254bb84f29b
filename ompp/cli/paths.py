"""The paths a command reads and writes: every output checked before any work, a video's
name for its outputs, per-video queries, and the eval table written whole."""

from __future__ import annotations

from pathlib import Path

from ompp.common.errors import OmppInputError


def write_results(path: Path, head: str, results: dict, failed: list[str]) -> None:
    """The eval table: JSON (every metric, per video and method) for a ``.json`` path, else
    the text table as printed; written whole or not at all."""
    import json

    from ompp.common.outputs import write_text
    from ompp.evaluation.evaluate import format_table
    if path.suffix == ".json":
        rows = {v: {m: x.as_dict() for m, x in r.items()} for v, r in results.items()}
        text = json.dumps(dict(settings=head, results=rows, failed=failed), indent=1,
                          default=float)
    else:
        text = "\n".join([head, format_table(results) if results else ""] +
                         [f"failed: {f}" for f in failed]) + "\n"
    write_text(path, text)


def check_outputs(out=None, overlay=None, rrd=None, work=None, inputs=None) -> None:
    """Every path a run will write, checked before any work (a bad one would otherwise
    fail only after the whole fit); none may be one of ``inputs`` (``{"the input video":
    path}``)."""
    from ompp.common.outputs import check_output, check_work_folder, refuse_overwriting
    if out is not None:
        check_output(out, "--out", ".npz")
    if overlay is not None:
        check_output(overlay, "--overlay", ".mp4")
    if rrd is not None:
        check_output(rrd, "--rrd", ".rrd")
    if work is not None:
        check_work_folder(work)
    refuse_overwriting({"--out": out, "--overlay": overlay, "--rrd": rrd}, inputs or {})


def video_name(path: Path) -> str:
    """A video's name for its outputs: the file's stem, or the folder's name (its parent's
    for a ``frames`` folder, as in TAP-Vid-style layouts)."""
    p = Path(path)
    if p.is_dir():
        return p.parent.name if p.name == "frames" and p.parent.name else p.name
    return p.stem


def queries_for(spec: Path, name: str) -> Path:
    """The queries of video ``name``: ``spec`` itself, or in a folder ``spec`` the file
    ``name.npy`` (or .txt, .csv)."""
    if not spec.is_dir():
        return spec
    for suffix in (".npy", ".txt", ".csv"):
        if (spec / f"{name}{suffix}").exists():
            return spec / f"{name}{suffix}"
    raise OmppInputError(f"--queries folder {str(spec)!r} has no {name}.npy, .txt or .csv")


def refuse(message: str):
    """A task that fails with ``message`` (a video that could not be opened)."""
    raise OmppInputError(message)
