"""The front page's overlay picture, ``docs/overlay_demo.jpg``: one frame of ``ompp demo``'s
tracks over its synthetic video (a sample of them, with their trails), so that the picture
shows what a user gets and carries no clip of a data set.

    ompp demo --out DEMO && \\
        python benchmarks/pictures/front_page_picture.py DEMO [docs/overlay_demo.jpg]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

SHOWN = 120
"""Tracks drawn: few enough that each trail reads at the page's size."""
QUALITY = 85
SCALE = 2
DIM = 0.55


def main(demo: Path, out: Path) -> None:
    import cv2

    from data_prep.video import read_video
    from ompp.common.indices import evenly_spaced
    from ompp.tracking.tracks import Tracks
    from ompp.viz.overlay import OverlayStyle, draw_tracks, overlay_colours
    frames = read_video(demo / "video" / "frames")
    t = Tracks.load(demo / "tracks.npz")
    keep = evenly_spaced(len(t.tracks), SHOWN)
    tracks, occ = t.tracks[keep], t.occluded[keep]
    h, w = frames.shape[1:3]
    # the frame where most of the drawn points are hidden: both kinds of marker show
    frame = int(np.argmax(occ.sum(0)[4:])) + 4
    cols = overlay_colours(tracks, occ, w, h, "position")
    # drawn at twice the size, on a dimmed copy of the frames, so the markers read on the
    # synthetic video's busy texture
    big = np.stack([cv2.resize(f, (SCALE * w, SCALE * h), interpolation=cv2.INTER_CUBIC)
                    for f in frames[: frame + 1]])
    big = (big * DIM).astype(np.uint8)
    img = draw_tracks(big, (tracks + 0.5) * SCALE - 0.5, occ[:, : frame + 1],
                      OverlayStyle(trail=8), colours=cols)[frame]
    cv2.imwrite(str(out), img[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, QUALITY])
    print(f"wrote {out.name}: frame {frame}, {len(keep)} tracks, {out.stat().st_size} bytes")


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2] if len(sys.argv) > 2 else "docs/overlay_demo.jpg"))
