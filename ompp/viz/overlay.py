"""Drawing tracks over frames (visible points filled, occluded ones hollow), writing them as
an H.264 mp4 and playing them inline in a notebook."""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ompp.common.errors import OmppInputError
from ompp.common.indices import evenly_spaced
from ompp.common.options import REMOVED_IN

OVERLAY_MAX_TRACKS = 1000
"""Tracks drawn by default: all of them up to this many, else this many spread evenly over
the queries (drawing dense tracking's every pixel would hide the video and take minutes)."""


REMOVED_COLOURS = ((255, 127, 14), (214, 39, 40), (31, 119, 180), (148, 103, 189),
                   (140, 86, 75), (227, 119, 194))
"""RGB of the matches each filter removed, filter k > 0 taking entry k - 1 (none is green:
green is for the matches kept)."""
KEPT_COLOUR = (40, 220, 90)


def removed_colour(k: int) -> tuple[int, int, int]:
    """The colour of the matches removed by filter k (k >= 1) of a chain."""
    return REMOVED_COLOURS[(k - 1) % len(REMOVED_COLOURS)]


def track_colours(n: int) -> np.ndarray:
    """(n, 3) uint8 RGB, spread over a cyclic colour map."""
    from matplotlib import colormaps
    cmap = colormaps["hsv"]
    return (np.array([cmap(k / max(n, 1))[:3] for k in range(n)]) * 255).astype(np.uint8)


def position_colours(xy: np.ndarray, width: int, height: int) -> np.ndarray:
    """(n, 2) positions (x, y) in a width x height frame -> (n, 3) uint8 RGB, hue from x and
    brightness from y, as TAP-Vid's visualisations colour dense tracks: neighbours share a
    colour, so a field of tracks reads as the surface it follows."""
    import cv2
    x = np.clip(np.nan_to_num(xy[:, 0]) / max(width - 1, 1), 0, 1)
    y = np.clip(np.nan_to_num(xy[:, 1]) / max(height - 1, 1), 0, 1)
    hsv = np.stack([x * 150, np.full_like(x, 230), 255 - y * 110], -1)
    return cv2.cvtColor(hsv.astype(np.uint8)[None], cv2.COLOR_HSV2RGB)[0]


def confidence_colours(conf: np.ndarray) -> np.ndarray:
    """(...,) confidence in [0, 1] -> (..., 3) uint8 RGB from red (0) through yellow to
    green (1), the colours of the overlay and the recording alike."""
    c = np.clip(np.nan_to_num(np.asarray(conf, np.float64)), 0, 1)
    r = np.where(c < 0.5, 230, 230 - (c - 0.5) * 2 * 190)
    g = np.where(c < 0.5, 40 + c * 2 * 180, 220)
    return np.stack([r, g, np.full_like(c, 40)], -1).astype(np.uint8)


COLOUR_BY = ("auto", "index", "position", "confidence")
"""How an overlay colours its tracks: ``index`` gives each its own hue, ``position`` colours
by where it starts (``position_colours``), ``auto`` picks ``position`` beyond
``POSITION_COLOURS_FROM`` tracks; ``confidence`` colours every point in every frame by its
confidence (``confidence_colours``: red 0, green 1)."""
POSITION_COLOURS_FROM = 64


def overlay_colours(tracks: np.ndarray, occluded: np.ndarray, width: int, height: int,
                    colour_by: str = "auto") -> np.ndarray:
    """(Q, 3) uint8 RGB of the tracks (Q, T, 2) (``COLOUR_BY``); a track's position is taken
    at its first visible frame."""
    if colour_by not in COLOUR_BY:
        raise ValueError(f"colour_by: expected one of {COLOUR_BY}, found {colour_by!r}")
    if colour_by == "index" or (colour_by == "auto" and len(tracks) < POSITION_COLOURS_FROM):
        return track_colours(len(tracks))
    first = np.argmax(~occluded, axis=1) if occluded.size else np.zeros(len(tracks), int)
    return position_colours(tracks[np.arange(len(tracks)), first], width, height)


def last_seen(tracks: np.ndarray, occluded: np.ndarray) -> np.ndarray:
    """(Q, T, 2) positions with each occluded entry replaced by the point's last visible
    position before it (its first visible one where it has none yet; unchanged where it is
    never visible): where to draw an annotated point that TAP-Vid gives no position while
    hidden."""
    out = np.array(tracks, dtype=np.float64, copy=True)
    vis = ~np.asarray(occluded, bool)
    q, t = vis.shape
    idx = np.where(vis, np.arange(t)[None], -1)
    prev = np.maximum.accumulate(idx, axis=1)
    nxt = np.flip(np.minimum.accumulate(np.flip(np.where(vis, np.arange(t)[None], t), 1), 1), 1)
    src = np.where(prev >= 0, prev, np.where(nxt < t, nxt, np.arange(t)[None]))
    return out[np.arange(q)[:, None], src]


def hidden_and_seen_again(occluded: np.ndarray, min_hidden: int = 3, count: int = 6
                          ) -> tuple[np.ndarray, tuple[int, int, int]]:
    """Tracks that are seen, then hidden for at least ``min_hidden`` frames in a row, then
    seen again, and three frames that show it: before, while and after most of them are
    hidden. ``occluded`` (Q, T) bool. Returns up to ``count`` track indices (those hidden
    at the most common hidden frame first) and (before, during, after) frame indices; no
    tracks and the frames (0, T // 2, T - 1) when none is hidden so."""
    occ = np.asarray(occluded, bool)
    q, t = occ.shape
    spans = {}
    for k in range(q):
        vis = np.flatnonzero(~occ[k])
        gaps = np.flatnonzero(np.diff(vis) > min_hidden)
        if len(gaps):
            g = gaps[np.argmax(np.diff(vis)[gaps])]
            spans[k] = (int(vis[g]), int(vis[g + 1]))     # last seen, seen again
    if not spans:
        return np.zeros(0, int), (0, t // 2, t - 1)
    hidden_at = np.zeros(t, int)
    for a, b in spans.values():
        hidden_at[a + 1:b] += 1
    during = int(np.argmax(hidden_at))
    picked = [k for k, (a, b) in spans.items() if a < during < b][:count]
    before = max(spans[k][0] for k in picked)
    after = min(spans[k][1] for k in picked)
    # every picked track is visible at ``before`` only if it was seen then: take the
    # latest frame at which all of them are visible, and the earliest after
    seen = ~occ[picked]
    ok_before = [f for f in range(during) if seen[:, f].all()]
    ok_after = [f for f in range(during + 1, t) if seen[:, f].all()]
    before = ok_before[-1] if ok_before else before
    after = ok_after[0] if ok_after else after
    return np.array(picked, int), (before, during, after)


def example_pick(occluded: np.ndarray, min_hidden: int = 3) -> tuple[int, int]:
    """(track, frame) of a point worth asking a tracker about: the first track that is
    hidden for at least ``min_hidden`` frames and seen again (``hidden_and_seen_again``), at
    the last frame before it is hidden; where none is, track 0 at its first visible frame."""
    picked, (before, _, _) = hidden_and_seen_again(occluded, min_hidden, 1)
    if len(picked):
        return int(picked[0]), int(before)
    return 0, int(np.argmax(~np.asarray(occluded, bool)[0]))


TRAIL = 6
"""Frames of each track's past drawn behind its point by default."""

OVERLAY_FPS = 24.0
"""An overlay's frame rate where the video gives none (``data_prep.video.DEFAULT_FPS``)."""


@dataclass(frozen=True)
class OverlayStyle:
    """How tracks are drawn over a video.

    fps: the written video's frame rate. max_tracks: at most this many tracks, spread
    evenly over the queries (None: ``overlay_limit`` of the frame size; 0: every one).
    trail: frames of each track's past drawn behind its point. colour_by: ``COLOUR_BY``.
    radius: a point's radius in pixels (None: ``marker_radius``). hide_occluded: leave
    occluded points out instead of drawing them hollow."""

    fps: float = OVERLAY_FPS
    max_tracks: int | None = None
    trail: int = TRAIL
    colour_by: str = "auto"
    radius: int | None = None
    hide_occluded: bool = False


def overlay_style(style, given: dict, where: str) -> OverlayStyle:
    """``style`` (an ``OverlayStyle``, a frame rate, or None) with the keyword arguments
    ``given`` that earlier releases took one by one, with a DeprecationWarning."""
    if style is None:
        style = OverlayStyle()
    elif not isinstance(style, OverlayStyle):
        style = OverlayStyle(fps=float(style))   # the frame rate, once the 5th argument
    unknown = sorted(set(given) - {f.name for f in dataclasses.fields(OverlayStyle)})
    if unknown:
        raise TypeError(f"{where}() got unexpected keyword arguments {unknown}")
    if given:
        warnings.warn(f"{where}(..., {', '.join(sorted(given))}=...): pass "
                      f"OverlayStyle({', '.join(sorted(given))}=...) instead "
                      f"(ompp.viz.overlay; the keywords go in {REMOVED_IN})",
                      DeprecationWarning, stacklevel=3)
    return dataclasses.replace(style, **given)


def marker_radius(height: int, width: int) -> int:
    """A point's radius in pixels: 1/120 of the frame's shorter side (4 px at 480 rows,
    18 at 4K), at least 3 so that a hollow ring is still a ring at 320x180."""
    return max(3, round(min(height, width) / 120))


def draw_tracks(frames: np.ndarray, tracks: np.ndarray, occluded: np.ndarray,
                style: OverlayStyle | None = None, colours: np.ndarray | None = None,
                **legacy) -> np.ndarray:
    """frames (T, H, W, 3) uint8 RGB, tracks (Q, T, 2) (x, y) in their pixels, occluded (Q, T).
    Returns new frames with each point drawn (filled where visible, hollow where occluded,
    or not at all with ``style.hide_occluded``: annotations give occluded points no
    position) and the last ``style.trail`` steps of its visible path; ``colours`` (Q, 3)
    RGB, or (Q, T, 3) for a colour per frame, default to ``track_colours``. (The
    ``trail``, ``radius`` and ``hide_occluded`` keywords of earlier releases still work,
    with a DeprecationWarning.)"""
    import cv2
    style = overlay_style(style, legacy, "draw_tracks")
    trail, radius, hide_occluded = style.trail, style.radius, style.hide_occluded
    out = np.array(frames, copy=True)
    if radius is None:
        radius = marker_radius(*out.shape[1:3])
    ring = max(1, radius // 3)      # a hollow point's outline: visible at any size
    line = max(1, radius // 4)
    cols = track_colours(len(tracks)) if colours is None else np.asarray(colours)
    for t in range(len(out)):
        img = out[t]
        for q in range(len(tracks)):
            c = tuple(int(v) for v in (cols[q, t] if cols.ndim == 3 else cols[q]))
            for s in range(max(0, t - trail), t):
                if not occluded[q, s] and not occluded[q, s + 1]:
                    p0 = tuple(int(round(v)) for v in tracks[q, s])
                    p1 = tuple(int(round(v)) for v in tracks[q, s + 1])
                    cv2.line(img, p0, p1, c, line, cv2.LINE_AA)
            if hide_occluded and occluded[q, t]:
                continue
            p = tuple(int(round(v)) for v in tracks[q, t])
            cv2.circle(img, p, radius, c, ring if occluded[q, t] else -1, cv2.LINE_AA)
    return out


def flow_colours(flow: np.ndarray, max_px: float | None = None) -> np.ndarray:
    """(H, W, 2) flow (dx, dy) -> (H, W, 3) uint8 RGB in the usual colour wheel: hue is the
    direction, saturation the length relative to ``max_px`` (default: the largest length)."""
    import cv2
    mag = np.linalg.norm(flow, axis=-1)
    ang = np.arctan2(flow[..., 1], flow[..., 0])
    top = float(max_px if max_px else max(mag.max(), 1e-6))
    hsv = np.zeros(flow.shape[:2] + (3,), np.uint8)
    hsv[..., 0] = ((ang + np.pi) / (2 * np.pi) * 179).astype(np.uint8)
    hsv[..., 1] = np.clip(mag / top * 255, 0, 255).astype(np.uint8)
    hsv[..., 2] = 255
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)


TRACK_SPACING = 6
"""A default overlay keeps about this many marker radii between drawn tracks, so that a
dense field stays readable on a small frame."""


def overlay_limit(height: int | None = None, width: int | None = None) -> int:
    """Tracks an overlay draws by default: ``OVERLAY_MAX_TRACKS``, fewer on a frame too small
    to show that many apart (one per ``TRACK_SPACING`` radii squared: about 150 at
    256x192, 700 at 854x480)."""
    if not height or not width:
        return OVERLAY_MAX_TRACKS
    cell = (TRACK_SPACING * marker_radius(height, width)) ** 2
    return int(min(OVERLAY_MAX_TRACKS, max(50, height * width // cell)))


def pick_tracks(n: int, max_tracks: int | None = None,
                frame_size: tuple[int, int] | None = None) -> np.ndarray:
    """Indices of the tracks to draw: all of ``n`` when ``max_tracks`` is 0, else at most
    ``max_tracks`` (default ``overlay_limit`` of ``frame_size`` (height, width)) spread
    evenly over them."""
    limit = overlay_limit(*(frame_size or (None, None))) if max_tracks is None else max_tracks
    if limit < 0:
        raise ValueError(f"max_tracks: expected 0 (all) or more, found {max_tracks}")
    return np.arange(n) if limit == 0 else evenly_spaced(n, limit)


def write_overlay(path: str | Path, frames: np.ndarray, tracks: np.ndarray,
                  occluded: np.ndarray, style: OverlayStyle | float | None = None,
                  confidence: np.ndarray | None = None, **legacy) -> int:
    """Draw tracks (Q, T, 2) (x, y) over frames (T, H, W, 3) and write them to ``path``
    (H.264 mp4 at ``style.fps``; a number for ``style`` is the frame rate), whole or not at
    all: each point with the last ``style.trail`` frames of its path, coloured as
    ``style.colour_by`` says (``COLOUR_BY``; ``confidence`` needs the (Q, T)
    ``confidence``). Returns how many tracks were drawn. (The ``fps``, ``max_tracks``,
    ``trail`` and ``colour_by`` keywords of earlier releases still work, with a
    DeprecationWarning.)"""
    from data_prep.video import write_video
    from ompp.common.outputs import atomic_output
    style = overlay_style(style, legacy, "write_overlay")
    colour_by = style.colour_by
    h, w = frames.shape[1:3]
    keep = pick_tracks(len(tracks), style.max_tracks, (h, w))
    if colour_by == "confidence":
        if confidence is None:
            raise OmppInputError("colour by confidence: these tracks have no confidence "
                                 "(tracks of another tracker, or an older file); expected "
                                 "tracks written by this version of ompp")
        cols = confidence_colours(np.asarray(confidence)[keep])
    else:
        cols = overlay_colours(tracks[keep], occluded[keep], w, h, colour_by)
    with atomic_output(path) as tmp:
        write_video(tmp, draw_tracks(frames, tracks[keep], occluded[keep], style,
                                     colours=cols), style.fps)
    return len(keep)


def show(tracks, video, fps: float | None = None, max_tracks: int | None = None,
         width: int = 640, colour_by: str = "auto"):
    """Play tracks over a video inline in a notebook (an HTML5 ``<video>`` of the H.264
    overlay), for users outside Rerun. ``tracks`` is an ``ompp.Tracks`` or an ``.npz`` path
    written by ``ompp track``; ``video`` a (T, H, W, 3) array, video file or frame folder;
    ``colour_by`` as ``write_overlay`` (``"confidence"``: each point by its confidence).
    Returns an ``IPython.display.HTML`` (the last line of a cell shows it)."""
    import base64
    import tempfile

    from IPython.display import HTML

    from data_prep.video import as_video, read_video, video_fps
    from ompp.tracking.tracks import Tracks
    t = tracks if isinstance(tracks, Tracks) else Tracks.load(tracks)
    src = as_video(video)
    frames = src if isinstance(src, np.ndarray) else read_video(src)
    if frames.shape[0] != t.tracks.shape[1]:
        raise ValueError(f"show: the tracks have {t.tracks.shape[1]} frames, the video "
                         f"{frames.shape[0]}")
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "overlay.mp4"
        write_overlay(path, frames, t.tracks, t.occluded, OverlayStyle(
            fps=fps or video_fps(src), max_tracks=max_tracks, colour_by=colour_by),
            confidence=t.confidence)
        data = base64.b64encode(path.read_bytes()).decode("ascii")
    return HTML(f'<video width="{width}" controls autoplay loop muted playsinline '
                f'src="data:video/mp4;base64,{data}"></video>')
