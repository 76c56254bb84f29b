"""The teaching scene: a synthetic video made so that every notebook lesson has something to
show, with exact truth for every point.

The camera pans sideways over a far wall, so nearer things slide faster (parallax). The
wall has three bands: a flat-coloured one near the top (no texture: flow and matches have
nothing to hold on to), a noise-textured one in the middle, and a band of one tile
repeated at the bottom (every patch looks like its neighbours a period away: the matches
that the filters must remove). In front of it, from far to near:

- a *walker*, a disc that moves right and passes behind the pillar (each of its points is
  hidden for several frames and comes out again: the re-identification that long-range
  matches allow and chained flow does not);
- a *crosser*, a square that moves left and passes over the walker;
- a *pillar*, a tall rectangle that stands still in the world, so it slides with the
  camera's parallax and hides what passes behind it;
- a *dart*, a small square nearest of all that crosses the frame fast.

Drawing order is depth order, so the depth test finds every occlusion (``exact_depth``).
The video, its tracks and its exact flow and depth come from ``data_prep.synthetic``
(``make_video``, ``exact_flow``, ``exact_depth``), which draw any spec with a
``build_layers``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from data_prep.synthetic import Layer, layers_of, texture, top_layer


@dataclass(frozen=True)
class TeachingSpec:
    """Size and content of the teaching scene. Speeds are in pixels per frame in the image,
    sizes in fractions of the frame's height unless stated."""

    width: int = 320
    height: int = 240
    n_frames: int = 32
    n_tracks: int = 300
    seed: int = 0
    camera_speed: float = 1.5
    """Image motion of the far wall from the camera's pan; a layer that stands still in the
    world at depth Z moves ``wall_depth / Z`` times as fast (the pillar)."""
    wall_depth: float = 10.0
    walker_depth: float = 7.0
    crosser_depth: float = 5.5
    pillar_depth: float = 4.0
    dart_depth: float = 3.0
    walker_speed: float = 4.0
    crosser_speed: float = 2.5
    dart_speed: float = 9.0
    """The fast mover: optical flow between consecutive frames must find a 9 px step on a
    small object."""
    walker_radius: float = 0.1
    pillar_half_width: float = 0.15
    """Half the pillar's width, in fractions of the frame's height: wider than the walker,
    so each walker point is hidden for several frames."""
    flat_from: float = 0.06
    """Where the flat band starts, as a share of the height: below a textured strip, so
    that no patch of it touches the frame's edge (where a descriptor sees the border)."""
    flat_share: float = 0.22
    """The share of the wall's height, from ``flat_from``, that is one flat colour."""
    repeat_share: float = 0.25
    """The bottom share of the wall covered by one repeated tile."""
    repeat_period: int = 14
    """The tile's size in pixels: the bottom band repeats itself once per patch of a
    feature matcher (DINOv2's 14 px patches, the dense SIFT stride), so every patch of it
    looks like every other and a match there is a guess."""

    def build_layers(self, rng: np.random.Generator) -> list[Layer]:
        """The layers, farthest first: wall, walker, crosser, pillar, dart."""
        return teaching_layers(self, rng)


def object_texture(rng: np.random.Generator, size: int) -> np.ndarray:
    """(size, size, 3) uint8: noise pulled strongly towards one random colour, so an object
    stands out against the muted wall and still has texture to track."""
    tint = rng.integers(0, 256, 3).astype(np.float32)
    return (0.4 * texture(rng, size) + 0.6 * tint).astype(np.uint8)


def wall_texture(spec: TeachingSpec, rng: np.random.Generator, size: int) -> np.ndarray:
    """(size, size, 3) uint8 texture of the far wall, centred on the frame's centre (the
    wall only pans sideways, so its bands stay at fixed frame rows)."""
    # muted, so that the objects in front stand out against it
    img = (0.6 * texture(rng, size) + 0.4 * 128).astype(np.uint8)
    top = size / 2 - spec.height / 2          # texture row of frame row 0
    flat_start = int(round(top + spec.flat_from * spec.height))
    flat_end = int(round(top + (spec.flat_from + spec.flat_share) * spec.height))
    repeat_start = int(round(top + (1 - spec.repeat_share) * spec.height))
    img[flat_start:flat_end] = rng.integers(90, 200, 3).astype(np.uint8)
    p = spec.repeat_period
    tile = texture(rng, p)
    cv2.circle(tile, (p // 3, p // 3), max(2, p // 5), (250, 250, 250), -1)
    cv2.line(tile, (0, p - 2), (p - 1, p - 2), (20, 20, 20), 2)
    reps = size // p + 2
    tiled = np.tile(tile, (reps, reps, 1))
    # phase so that the tile repeats every ``p`` frame pixels from the band's first row
    img[repeat_start:] = tiled[: size - repeat_start, :size]
    return img


def teaching_layers(spec: TeachingSpec, rng: np.random.Generator) -> list[Layer]:
    """The scene's layers, farthest first (drawing order is depth order)."""
    w, h, n = spec.width, spec.height, spec.n_frames
    wall_size = int(max(w, h) + 2 * spec.camera_speed * n + 16)
    cam = spec.camera_speed
    pillar_speed = cam * spec.wall_depth / spec.pillar_depth
    r = spec.walker_radius * h
    obj_size = int(3 * r)
    # The crosser passes over the walker a quarter of the way in; the walker passes behind
    # the pillar at two thirds, so it is seen, hidden and seen again.
    walker_x0 = 0.12 * w
    crosser_x0 = walker_x0 + (spec.walker_speed + spec.crosser_speed) * 0.25 * (n - 1)
    pillar_x0 = walker_x0 + (spec.walker_speed + pillar_speed) * 0.65 * (n - 1)
    wall = Layer(wall_texture(spec, rng, wall_size), (w / 2, h / 2), (-cam, 0.0), (0.0, 0.0),
                 0.0, None, depth=spec.wall_depth)
    walker = Layer(object_texture(rng, obj_size), (walker_x0, 0.5 * h),
                   (spec.walker_speed, 0.0), (0.04 * h, 0.2), 0.02, r, depth=spec.walker_depth)
    crosser = Layer(object_texture(rng, obj_size), (crosser_x0, 0.62 * h),
                    (-spec.crosser_speed, 0.0), (0.03 * h, 0.3), -0.03, 0.9 * r, square=True,
                    depth=spec.crosser_depth)
    half = spec.pillar_half_width * h
    pillar = Layer(object_texture(rng, int(2.2 * 0.4 * h)), (pillar_x0, 0.45 * h),
                   (-pillar_speed, 0.0), (0.0, 0.0), 0.0, half, square=True,
                   depth=spec.pillar_depth, aspect=0.4 / spec.pillar_half_width)
    f = spec.dart_speed
    dart = Layer(object_texture(rng, obj_size),
                 (w / 2 - 0.45 * f * (n - 1), h / 2 - 0.2 * f * (n - 1)),
                 (0.9 * f, 0.4 * f), (0.0, 0.0), 0.08, 0.45 * r, square=True,
                 depth=spec.dart_depth)
    return [wall, walker, crosser, pillar, dart]


TEACHING_LAYERS = ("wall", "walker", "crosser", "pillar", "dart")
"""The layers' names, in ``teaching_layers``'s order (an index into it)."""


def query_layers(spec: TeachingSpec, queries: np.ndarray,
                 size: tuple[int, int] | None = None) -> np.ndarray:
    """(Q,) int: the layer (an index into ``TEACHING_LAYERS``) that each query (t, x, y)
    lies on, in pixels of frames of ``size`` (W, H; default the spec's)."""
    layers = layers_of(spec)
    q = np.asarray(queries, np.float64).reshape(-1, 3)
    scale = (1.0, 1.0) if size is None else (spec.width / size[0], spec.height / size[1])
    out = np.zeros(len(q), int)
    for k, (t, x, y) in enumerate(q):
        out[k] = top_layer(layers, np.array([x * scale[0], y * scale[1]]), int(t))
    return out
