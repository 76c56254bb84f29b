"""Wall time of each notebook in its full (non-smoke) setting, executed headless.

    python benchmarks/speed/notebook_times.py [--smoke] [--only 07] [--out DIR]

Run it on a quiet machine: the evaluation notebook uses two worker processes."""

import argparse
import tempfile
from pathlib import Path

from ompp.viz.notebook_run import notebooks_dir, run_notebook


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--smoke", action="store_true")
    ap.add_argument("--only", default="", help="run the notebooks whose name starts so")
    ap.add_argument("--out", default=None, help="keep recordings, work folders and the "
                    "executed notebooks here")
    args = ap.parse_args()
    out = Path(args.out or tempfile.mkdtemp(prefix="ompp-notebooks-"))
    for path in sorted(notebooks_dir().glob(f"{args.only}*.ipynb")):
        seconds = run_notebook(path, out / path.stem, smoke=args.smoke, keep_outputs=True)
        sizes = sum(p.stat().st_size for p in (out / path.stem).glob("*.rrd")) / 2**20
        print(f"{path.name:<34} {seconds:7.1f} s   recordings {sizes:6.2f} MiB", flush=True)


if __name__ == "__main__":
    main()
