"""A synthetic video with exact ground-truth tracks and real occlusions.

A textured background translates; textured discs and squares move over it along smooth
paths while rotating, in a fixed depth order; two of them cross, so the upper one hides the
lower one for a while. Every point of every layer has a known position in every frame, and
it is visible exactly where its layer is the top one there and inside the frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ompp.common.pixels import CENTRES, in_frame


@dataclass(frozen=True)
class SyntheticSpec:
    """Size and content of a synthetic video."""

    width: int = 256
    height: int = 192
    n_frames: int = 24
    n_tracks: int = 300
    seed: int = 0
    background_speed: float = 1.5
    """Background translation in pixels per frame."""
    object_speed: float = 4.0
    """Speed of the crossing objects in pixels per frame."""
    fast_speed: float = 0.0
    """Speed of a small extra object that darts diagonally across the frame above all the
    others, in pixels per frame (0: none): fast motion that optical flow finds hard."""
    background_depth: float = 10.0
    """Depth of the background layer in ``exact_depth`` (camera depth units)."""
    layer_depth_ratio: float = 0.8
    """Each layer above lies at this fraction of the depth of the one below it: the drawing
    order is the depth order, so a depth test sees every occlusion."""

    def build_layers(self, rng: np.random.Generator) -> list[Layer]:
        """The layers, bottom first (``make_layers``)."""
        return make_layers(self, rng)


@dataclass(frozen=True)
class SyntheticVideo:
    frames: np.ndarray    # (T, H, W, 3) uint8 RGB
    points: np.ndarray    # (N, T, 2) float32 (x, y)
    occluded: np.ndarray  # (N, T) bool, True where not visible

    def save(self, folder: str | Path) -> Path:
        """Write the TAP-Vid-like layout: frames/00000.png.. and annotations.npz."""
        folder = Path(folder)
        (folder / "frames").mkdir(parents=True, exist_ok=True)
        for t, f in enumerate(self.frames):
            cv2.imwrite(str(folder / "frames" / f"{t:05d}.png"), cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
        h, w = self.frames.shape[1:3]
        np.savez(folder / "annotations.npz", points=self.points, occluded=self.occluded,
                 height=h, width=w)
        return folder


def texture(rng: np.random.Generator, size: int) -> np.ndarray:
    """(size, size, 3) uint8 multi-scale colour noise with blobs: trackable everywhere."""
    out = np.zeros((size, size, 3), np.float32)
    for cells, amp in ((4, 0.5), (16, 0.3), (size // 3, 0.35)):
        small = rng.random((cells, cells, 3)).astype(np.float32)
        out += amp * cv2.resize(small, (size, size), interpolation=cv2.INTER_CUBIC)
    img = np.clip(out / 1.15 * 255, 0, 255).astype(np.uint8)
    for _ in range(size // 6):
        c = tuple(int(v) for v in rng.integers(0, size, 2))
        col = tuple(int(v) for v in rng.integers(0, 256, 3))
        cv2.circle(img, c, int(rng.integers(2, 6)), col, -1)
    return img


@dataclass(frozen=True)
class Layer:
    """A rigid textured layer: frame point p = R(angle(t)) q + centre(t), q in texture pixels
    relative to the texture centre. ``radius`` None is the unbounded background."""

    tex: np.ndarray
    centre0: tuple[float, float]
    velocity: tuple[float, float]
    wobble: tuple[float, float]  # amplitude of a sinusoidal y motion, and its angular speed
    spin: float                  # radians per frame
    radius: float | None
    square: bool = False
    depth: float | None = None
    """Camera depth of the layer in ``exact_depth`` (None: the plain video's rule, each layer
    ``layer_depth_ratio`` nearer than the one below)."""
    aspect: float = 1.0
    """A square's half-height over its half-width (``radius``): other than 1, a rectangle."""

    def pose(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        cx = self.centre0[0] + self.velocity[0] * t
        cy = self.centre0[1] + self.velocity[1] * t + self.wobble[0] * np.sin(self.wobble[1] * t)
        return cx, cy, self.spin * t

    def to_layer(self, p: np.ndarray, t) -> np.ndarray:
        cx, cy, a = self.pose(np.asarray(t, np.float64))
        dx, dy = p[..., 0] - cx, p[..., 1] - cy
        c, s = np.cos(a), np.sin(a)
        return np.stack([c * dx + s * dy, -s * dx + c * dy], -1)

    def to_frame(self, q: np.ndarray, t) -> np.ndarray:
        cx, cy, a = self.pose(np.asarray(t, np.float64))
        c, s = np.cos(a), np.sin(a)
        return np.stack([c * q[..., 0] - s * q[..., 1] + cx,
                         s * q[..., 0] + c * q[..., 1] + cy], -1)

    def covers(self, q: np.ndarray) -> np.ndarray:
        if self.radius is None:
            return np.ones(q.shape[:-1], bool)
        if self.square:
            return np.maximum(np.abs(q[..., 0]), np.abs(q[..., 1]) / self.aspect) < self.radius
        return np.linalg.norm(q, axis=-1) < self.radius


def tinted(rng: np.random.Generator, size: int) -> np.ndarray:
    """An object texture pulled towards one random colour, so objects stand out."""
    tint = rng.integers(0, 256, 3).astype(np.float32)
    return (0.55 * texture(rng, size) + 0.45 * tint).astype(np.uint8)


def make_layers(spec: SyntheticSpec, rng: np.random.Generator) -> list[Layer]:
    w, h, n = spec.width, spec.height, spec.n_frames
    bg_size = int(max(w, h) + 2 * spec.background_speed * n + 16)
    v = spec.object_speed
    r = 0.17 * h
    span = v * (n - 1)
    bg_velocity = (-spec.background_speed, -0.3 * spec.background_speed)
    layers = [Layer(texture(rng, bg_size), (w / 2, h / 2), bg_velocity, (0.0, 0.0), 0.0, None)]
    # two objects that cross: the lower goes right, the upper (added later) goes left
    layers.append(Layer(tinted(rng, int(3 * r)), (w / 2 - span / 2, 0.45 * h), (v, 0.0),
                        (0.06 * h, 0.25), 0.02, r))
    layers.append(Layer(tinted(rng, int(3 * r)), (w / 2 + span / 2, 0.55 * h), (-v, 0.0),
                        (0.05 * h, 0.3), -0.03, 0.9 * r, square=True))
    layers.append(Layer(tinted(rng, int(3 * r)), (0.2 * w, 0.2 * h), (0.3 * v, 0.25 * v),
                        (0.0, 0.0), 0.05, 0.6 * r))
    if spec.fast_speed > 0:
        f = spec.fast_speed
        # drawn last, so on top; it crosses the frame corner to corner once
        start = (w / 2 - 0.45 * f * (n - 1), h / 2 - 0.2 * f * (n - 1))
        layers.append(Layer(tinted(rng, int(2 * r)), start, (0.9 * f, 0.4 * f), (0.0, 0.0),
                            0.08, 0.45 * r, square=True))
    return layers


def top_layer(layers: list[Layer], p: np.ndarray, t) -> np.ndarray:
    """Index of the top layer at frame points p (..., 2) in frame t."""
    top = np.zeros(p.shape[:-1], np.int64)
    for k, lay in enumerate(layers[1:], start=1):
        top = np.where(lay.covers(lay.to_layer(p, t)), k, top)
    return top


def render(layers: list[Layer], t: int, w: int, h: int) -> np.ndarray:
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    p = np.stack([xs, ys], -1)
    out = np.zeros((h, w, 3), np.uint8)
    top = top_layer(layers, p, t)
    for k, lay in enumerate(layers):
        q = lay.to_layer(p, t) + lay.tex.shape[0] / 2
        img = cv2.remap(lay.tex, q[..., 0].astype(np.float32), q[..., 1].astype(np.float32),
                        cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        out[top == k] = img[top == k]
    return out


def make_video(spec: SyntheticSpec = SyntheticSpec()) -> SyntheticVideo:
    """Render the video and sample ``n_tracks`` ground-truth tracks (half on objects).
    ``spec`` is a ``SyntheticSpec`` or any spec with the same size fields and a
    ``build_layers(rng)`` (the teaching scene's)."""
    if spec.n_frames < 2 or spec.width < 16 or spec.height < 16:
        raise ValueError(f"synthetic video too small: {spec}")
    rng = np.random.default_rng(spec.seed)
    layers = spec.build_layers(rng)
    w, h, n = spec.width, spec.height, spec.n_frames
    frames = np.stack([render(layers, t, w, h) for t in range(n)])
    # sample query pixels on random frames, half of them on objects
    t0 = rng.integers(0, n, spec.n_tracks * 8)
    p0 = rng.random((spec.n_tracks * 8, 2)) * [w - 1, h - 1]
    owner = np.array([top_layer(layers, p0[k], t0[k]) for k in range(len(p0))])
    on_obj = np.flatnonzero(owner > 0)[: spec.n_tracks // 2]
    on_bg = np.flatnonzero(owner == 0)[: spec.n_tracks - len(on_obj)]
    pick = np.concatenate([on_obj, on_bg])
    ts = np.arange(n, dtype=np.float64)
    points = np.zeros((len(pick), n, 2), np.float32)
    occluded = np.zeros((len(pick), n), bool)
    for row, k in enumerate(pick):
        lay = layers[owner[k]]
        q = lay.to_layer(p0[k], t0[k])
        traj = np.stack([lay.to_frame(q, t) for t in ts])
        tops = np.array([top_layer(layers, traj[t], t) for t in range(n)])
        # among the pixel centres, as the flows' checks count it (the truth the chain
        # and the fit are held to in the tests)
        inside = in_frame(traj, w, h, CENTRES)
        points[row] = traj
        occluded[row] = ~(inside & (tops == owner[k]))
    return SyntheticVideo(frames, points, occluded)


def layers_of(spec: SyntheticSpec) -> list[Layer]:
    """The layers ``make_video(spec)`` draws (the same random stream, so the same layers)."""
    return spec.build_layers(np.random.default_rng(spec.seed))


def _pixels(w: int, h: int) -> np.ndarray:
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    return np.stack([xs, ys], -1)


def exact_flow(spec: SyntheticSpec, i: int, j: int, layers: list[Layer] | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
    """The true motion of every pixel of frame i to frame j: flow (H, W, 2) float32 (dx, dy)
    and (H, W) bool where the point is visible in frame j too (the same layer on top there,
    inside the frame): what a perfect optical flow with a perfect cycle check gives."""
    layers = layers if layers is not None else layers_of(spec)
    w, h = spec.width, spec.height
    p = _pixels(w, h)
    top = top_layer(layers, p, i)
    dst = np.zeros_like(p)
    for k, lay in enumerate(layers):
        on = top == k
        if on.any():
            dst[on] = lay.to_frame(lay.to_layer(p[on], i), j)
    inside = in_frame(dst, w, h, CENTRES)
    visible = inside & (top_layer(layers, dst, j) == top)
    return (dst - p).astype(np.float32), visible


def exact_depth(spec: SyntheticSpec, layers: list[Layer] | None = None) -> np.ndarray:
    """(T, H, W) float32 depth of the top layer at every pixel of every frame: the
    background at ``background_depth``, each layer above ``layer_depth_ratio`` nearer."""
    layers = layers if layers is not None else layers_of(spec)
    p = _pixels(spec.width, spec.height)
    depths = np.array([lay.depth if lay.depth is not None else
                       spec.background_depth * spec.layer_depth_ratio ** k
                       for k, lay in enumerate(layers)], np.float64)
    return np.stack([depths[top_layer(layers, p, t)]
                     for t in range(spec.n_frames)]).astype(np.float32)


def wrong_matches(spec, i: int, j: int, xy: np.ndarray, tol_px: float,
                  size: tuple[int, int] | None = None) -> np.ndarray:
    """(N,) bool: which of the matches ``xy`` (N, 4) (x_i, y_i, x_j, y_j), in pixels of
    frames of ``size`` (W, H; default the spec's own), are wrong: the end in frame j lies
    more than ``tol_px`` (in those pixels) from where the exact motion carries the start, or
    the start is hidden in frame j. ``spec`` is any spec ``make_video`` draws."""
    flow, visible = exact_flow(spec, i, j)
    w, h = spec.width, spec.height
    sx, sy = (1.0, 1.0) if size is None else (w / size[0], h / size[1])
    xy = np.asarray(xy, np.float64).reshape(-1, 4)
    a = xy[:, :2] * [sx, sy]
    b = xy[:, 2:] * [sx, sy]
    p = np.clip(np.round(a), 0, [w - 1, h - 1]).astype(int)
    carried = a + flow[p[:, 1], p[:, 0]]
    err = np.linalg.norm((b - carried) / [sx, sy], axis=1)
    return (err > tol_px) | ~visible[p[:, 1], p[:, 0]]
