"""The paper's filters for long-term matches between dense feature maps (appendix B).

Every function is pure and works on one or two feature maps ``(h, w, C)`` of one frame each
(DINOv2 patch tokens, or a weight-free dense descriptor), with positions as patch
coordinates ``(x, y)`` (column, row). Features need not be normalised; similarities are
cosines. Thresholds come from ``MatchFilterConfig``; the release's values are its defaults.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from data_prep.matches import Matches
from ompp.common.errors import OmppInputError


RELEASE_DENSITY_PATCHES = 32.0 / 14.0
"""The release's pixel density filter, 32 px, in its 14 px DINOv2 patches: the radius never
drops below this many patches, so a coarse patch grid (dense SIFT on a small frame) is not
filtered away whole."""


def _check_map(feat: np.ndarray, name: str = "feature map") -> np.ndarray:
    f = np.asarray(feat, np.float32)
    if f.ndim != 3 or f.shape[0] < 1 or f.shape[1] < 1:
        raise OmppInputError(f"expected a {name} of shape (h, w, C); got {f.shape}")
    return f


def normalise(feat: np.ndarray) -> np.ndarray:
    """(h, w, C) -> the same with unit-length feature vectors (zero vectors stay zero)."""
    f = _check_map(feat)
    n = np.linalg.norm(f, axis=-1, keepdims=True)
    return f / np.maximum(n, 1e-12)


def patch_xy(flat: np.ndarray, width: int) -> np.ndarray:
    """Flat patch indices (N,) of a map ``width`` patches wide -> (N, 2) float32 (x, y)."""
    flat = np.asarray(flat)
    return np.stack([flat % width, flat // width], 1).astype(np.float32)


def mutual_max_matches(feat_a: np.ndarray, feat_b: np.ndarray, min_cos: float
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mutual maximum: patch p of a and q of b match when q is p's most similar patch in b,
    p is q's in a, and their cosine exceeds ``min_cos`` (theta_m, 0.75).

    Returns xy_a (N, 2), xy_b (N, 2) patch coordinates and their cosines (N,)."""
    a, b = normalise(feat_a), normalise(feat_b)
    wa, wb = a.shape[1], b.shape[1]
    fa, fb = a.reshape(-1, a.shape[-1]), b.reshape(-1, b.shape[-1])
    if fa.shape[1] != fb.shape[1]:
        raise OmppInputError(f"feature maps have {fa.shape[1]} and {fb.shape[1]} channels: "
                             "expected the same")
    sim = fa @ fb.T
    best_b = sim.argmax(1)
    best_a = sim.argmax(0)
    ia = np.flatnonzero(best_a[best_b] == np.arange(len(fa)))
    ib = best_b[ia]
    cos = sim[ia, ib]
    keep = cos > min_cos
    return patch_xy(ia[keep], wa), patch_xy(ib[keep], wb), cos[keep].astype(np.float32)


def background_mask(feat: np.ndarray, theta_s: float, n_s: int) -> np.ndarray:
    """(h, w) bool, True where a patch is distinctive: fewer than ``n_s`` other patches of
    its own map have a cosine above ``theta_s`` with it (the release: 0.55, 100). Sky, water
    and other repeated background fail."""
    f = normalise(feat)
    h, w, c = f.shape
    flat = f.reshape(-1, c)
    similar = (flat @ flat.T > theta_s).sum(1) - (np.linalg.norm(flat, axis=1) > 0)
    return (similar < n_s).reshape(h, w)


def local_similarity(feat: np.ndarray, radius: int, window: str = "release") -> np.ndarray:
    """(h, w) float32: summed cosine between each patch and every patch of its window,
    itself included; the window stops at the map's border. ``window="paper"``: the
    (2 radius + 1)^2 window centred on the patch; "release": offsets -radius .. radius - 1
    (the release slices ``featmap[y-5:y+5, x-5:x+5]`` with exclusive ends: 10 x 10)."""
    if window not in ("release", "paper"):
        raise ValueError(f"expected window 'release' or 'paper', got {window!r}")
    f = normalise(feat)
    h, w, _ = f.shape
    out = np.zeros((h, w), np.float32)
    stop = radius if window == "release" else radius + 1
    # offsets as large as the map reach no patch (and would give mismatched slices)
    for dy in range(-min(radius, h - 1), min(stop, h)):
        for dx in range(-min(radius, w - 1), min(stop, w)):
            ys, yd = slice(max(0, dy), h + min(0, dy)), slice(max(0, -dy), h + min(0, -dy))
            xs, xd = slice(max(0, dx), w + min(0, dx)), slice(max(0, -dx), w + min(0, -dx))
            out[yd, xd] += (f[yd, xd] * f[ys, xs]).sum(-1)
    return out


def local_noise_mask(feat: np.ndarray, radius: int, low: float, high: float,
                     window: str = "release") -> np.ndarray:
    """(h, w) bool, True where the summed local similarity (``local_similarity``) lies in
    (``low``, ``high``): a patch unlike its neighbourhood is noise, one equal to all of it
    is flat texture (the release: radius 5, its 10 x 10 window, and (30, 100); with at most
    100 cells the upper bound never rejects there)."""
    s = local_similarity(feat, radius, window)
    return (s > low) & (s < high)


def sample_mask(mask: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """(N,) bool: ``mask`` (h, w) at the nearest cell of each (x, y); False off the map."""
    m = np.asarray(mask, bool)
    xy = np.asarray(xy, np.float64).reshape(-1, 2)
    x, y = np.round(xy[:, 0]).astype(int), np.round(xy[:, 1]).astype(int)
    inside = (x >= 0) & (x < m.shape[1]) & (y >= 0) & (y < m.shape[0])
    out = np.zeros(len(xy), bool)
    out[inside] = m[y[inside], x[inside]]
    return out


def sparsity_filter(xy_a: np.ndarray, xy_b: np.ndarray, neighbours: int, radius: float,
                    rounds: int) -> np.ndarray:
    """(N,) bool: keep a match whose ``neighbours`` nearest other matches all lie closer
    than ``radius`` (Euclidean) to it in both frames; repeated ``rounds`` times on the
    survivors (the release's ``sparse_filter``: 2 neighbours, 4 patches, twice; then once in
    pixels with 32 px). Isolated matches are usually wrong. (N, 2) positions (x, y)."""
    xy_a, xy_b = np.asarray(xy_a, np.float64), np.asarray(xy_b, np.float64)
    if xy_a.shape != xy_b.shape or xy_a.ndim != 2 or xy_a.shape[1] != 2:
        raise OmppInputError(f"expected two (N, 2) position arrays; got {xy_a.shape} and "
                             f"{xy_b.shape}")
    keep = np.ones(len(xy_a), bool)
    for _ in range(rounds):
        idx = np.flatnonzero(keep)
        if len(idx) <= neighbours:
            keep[:] = False
            break
        ok = np.ones(len(idx), bool)
        for pts in (xy_a[idx], xy_b[idx]):
            d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
            np.fill_diagonal(d, np.inf)
            near = np.partition(d, neighbours - 1, axis=1)[:, :neighbours]
            ok &= (near < radius).all(axis=1)
        keep[idx[~ok]] = False
    return keep


def patch_to_pixel(xy: np.ndarray, map_size: tuple[int, int], frame_size: tuple[int, int]
                   ) -> np.ndarray:
    """Patch coordinates (N, 2) of a (w, h) map -> pixel centres (N, 2) in a (W, H) frame."""
    (w, h), (fw, fh) = map_size, frame_size
    scale = np.array([fw / w, fh / h], np.float64)
    return ((np.asarray(xy, np.float64) + 0.5) * scale - 0.5).astype(np.float32)


def similar_limit(cfg, patches: int) -> int:
    """The background filter's N_s on a map of ``patches`` patches: ``cfg``'s count
    (``background_max_similar``) scaled from ``background_map_patches`` to this map's size,
    at least 1 (``cfg`` is a MatchFilterConfig)."""
    if cfg.background_map_patches <= 0:
        return cfg.background_max_similar
    return max(1, round(cfg.background_max_similar * patches / cfg.background_map_patches))


def distinctive_mask(feat: np.ndarray, cfg) -> np.ndarray:
    """(h, w) bool: patches of one frame that pass the background filter (its count scaled
    to the map's size, ``similar_limit``) and (when ``cfg.local_radius`` > 0) the local
    noise filter; ``cfg`` is a MatchFilterConfig. It depends on the frame alone, so a frame
    in many pairs needs it once."""
    h, w = np.shape(feat)[:2]
    keep = background_mask(feat, cfg.background_theta, similar_limit(cfg, h * w))
    if cfg.local_radius > 0:
        keep &= local_noise_mask(feat, cfg.local_radius, cfg.local_low, cfg.local_high,
                                 cfg.local_window)
    return keep


@dataclass(frozen=True)
class FrameMasks:
    """What is known of one frame of a pair before matching: its (H, W) bool validity mask
    in pixels (None: every pixel valid) and its (h, w) bool distinctive-patch mask
    (``distinctive_mask``; None: computed when needed)."""

    valid: np.ndarray | None = None
    distinct: np.ndarray | None = None


NO_MASKS = (FrameMasks(), FrameMasks())


def filter_stages(feat_a: np.ndarray, feat_b: np.ndarray, frame_size: tuple[int, int],
                  cfg, density_px: float,
                  masks: tuple[FrameMasks, FrameMasks] = NO_MASKS
                  ) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """The release's chain for one frame pair, in its order, as the matches left after each
    stage: ``mutual max`` (mutual nearest patches above ``cfg.mutual_min_cos``),
    ``background + local noise`` in both frames (``distinctive_mask``, computed here unless
    ``masks`` (``FrameMasks`` of frames a and b) hold it), ``sparsity``, ``validity`` (the
    frames' (H, W) validity masks, when ``masks`` hold them) and ``density`` (the sparsity
    filter once more, in pixels: a match stays when its nearest matches lie within
    ``density_px``; 0 skips it).

    ``cfg`` is a ``MatchFilterConfig``; ``frame_size`` is (W, H) in pixels. Returns
    (stage name, matches (N, 4) float32 (x_a, y_a, x_b, y_b) in pixels, cosines (N,))."""
    size_a, size_b = feat_a.shape[1::-1], feat_b.shape[1::-1]
    (valid_a, distinct_a), (valid_b, distinct_b) = ((m.valid, m.distinct) for m in masks)

    def stage(name, xa, xb, cos):
        xy = np.concatenate([patch_to_pixel(xa, size_a, frame_size),
                             patch_to_pixel(xb, size_b, frame_size)], 1)
        return name, xy.astype(np.float32), cos.astype(np.float32)

    xa, xb, cos = mutual_max_matches(feat_a, feat_b, cfg.mutual_min_cos)
    out = [stage("mutual max", xa, xb, cos)]
    if distinct_a is None:
        distinct_a = distinctive_mask(feat_a, cfg)
    if distinct_b is None:
        distinct_b = distinctive_mask(feat_b, cfg)
    keep = sample_mask(distinct_a, xa) & sample_mask(distinct_b, xb)
    xa, xb, cos = xa[keep], xb[keep], cos[keep]
    out.append(stage("background + local noise", xa, xb, cos))
    keep = sparsity_filter(xa, xb, cfg.sparsity_neighbours, cfg.sparsity_radius,
                           cfg.sparsity_rounds)
    xa, xb, cos = xa[keep], xb[keep], cos[keep]
    out.append(stage("sparsity", xa, xb, cos))
    _, xy, cos = out[-1]
    keep = np.ones(len(cos), bool)
    if valid_a is not None:
        keep &= sample_mask(valid_a, xy[:, :2])
    if valid_b is not None:
        keep &= sample_mask(valid_b, xy[:, 2:])
    xy, cos = xy[keep], cos[keep]
    out.append(("validity", xy, cos))
    if density_px > 0:
        patch_px = max(frame_size[0] / size_a[0], frame_size[1] / size_a[1])
        radius = max(density_px, RELEASE_DENSITY_PATCHES * patch_px)
        keep = sparsity_filter(xy[:, :2], xy[:, 2:], cfg.sparsity_neighbours, radius, 1)
        xy, cos = xy[keep], cos[keep]
    out.append(("density", xy, cos))
    return out


def filtered_matches(feat_a: np.ndarray, feat_b: np.ndarray, frame_size: tuple[int, int],
                     cfg, density_px: float, masks: tuple[FrameMasks, FrameMasks] = NO_MASKS
                     ) -> tuple[np.ndarray, np.ndarray]:
    """The matches that pass every stage of ``filter_stages``: (N, 4) float32 (x_a, y_a,
    x_b, y_b) in pixels and their cosines (N,)."""
    _, xy, cos = filter_stages(feat_a, feat_b, frame_size, cfg, density_px, masks)[-1]
    return xy, cos


def feature_map_matches(feats: Mapping[int, np.ndarray], pairs: list[tuple[int, int]],
                        frame_size: tuple[int, int], cfg, density_px: float,
                        valid: Mapping[int, np.ndarray] | None = None) -> Matches:
    """``filtered_matches`` for every frame pair, from one feature map per frame (DINOv2 or
    a dense descriptor), with each frame's distinctive-patch mask computed once; ``valid``
    holds each frame's (H, W) validity mask (the eroded depth validity) when there is one."""
    distinct = {f: distinctive_mask(feats[f], cfg) for f in sorted({f for p in pairs for f in p})}
    per_pair, scores = [], []
    for i, j in pairs:
        masks = tuple(FrameMasks(None if valid is None else valid[f], distinct[f])
                      for f in (i, j))
        xy, sc = filtered_matches(feats[i], feats[j], frame_size, cfg, density_px, masks)
        per_pair.append(xy)
        scores.append(sc)
    return Matches.from_lists(pairs, per_pair, scores)


def removed_matches(before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """The rows of ``before`` (N, 4) that are not rows of ``after``: what a filter removed."""
    kept = {tuple(r) for r in np.asarray(after).tolist()}
    rows = [r for r in np.asarray(before).tolist() if tuple(r) not in kept]
    return np.asarray(rows, np.float64).reshape(-1, 4)


def removals(stages) -> list[tuple[int, str, np.ndarray]]:
    """What each filter of a chain removed: ``stages`` is ``data_prep.prepare.match_stages``'
    list of (name, (N, 4) x_i, y_i, x_j, y_j survivors, ...), the first the raw matches;
    returns (k, filter name, (M, 4) removed) for each filter k = 1, 2, ..."""
    return [(n, stages[n][0], removed_matches(stages[n - 1][1], stages[n][1]))
            for n in range(1, len(stages))]
