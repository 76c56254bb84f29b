"""Long-term matches between distant frames, in the format every matcher writes.

``Matches`` holds, for K frame pairs (i, j) with i < j, the matched pixel positions
(x_i, y_i, x_j, y_j) and a score in [0, 1]. The weight-free default matches SIFT keypoints
(mutual nearest neighbours plus Lowe's ratio test); the DINOv2 path writes the same format.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from data_prep.scene_files import write_atomic


@dataclass(frozen=True)
class Matches:
    pairs: np.ndarray    # (K, 2) int32 frame indices (i, j), i < j
    offsets: np.ndarray  # (K + 1,) int64: matches of pair k are rows offsets[k]:offsets[k+1]
    xy: np.ndarray       # (M, 4) float32 (x_i, y_i, x_j, y_j) in working pixels
    score: np.ndarray    # (M,) float32

    @staticmethod
    def empty() -> "Matches":
        return Matches(np.zeros((0, 2), np.int32), np.zeros(1, np.int64),
                       np.zeros((0, 4), np.float32), np.zeros(0, np.float32))

    @staticmethod
    def from_lists(pairs: list[tuple[int, int]], per_pair: list[np.ndarray],
                   scores: list[np.ndarray]) -> "Matches":
        keep = [k for k, m in enumerate(per_pair) if len(m)]
        if not keep:
            return Matches.empty()
        counts = [len(per_pair[k]) for k in keep]
        return Matches(np.asarray([pairs[k] for k in keep], np.int32),
                       np.concatenate([[0], np.cumsum(counts)]).astype(np.int64),
                       np.concatenate([per_pair[k] for k in keep]).astype(np.float32),
                       np.concatenate([scores[k] for k in keep]).astype(np.float32))

    def __len__(self) -> int:
        return len(self.xy)

    def of_pair(self, k: int) -> np.ndarray:
        return self.xy[self.offsets[k]:self.offsets[k + 1]]

    def filtered(self, keep) -> "Matches":
        """The matches for which ``keep(k, xy)`` ((M_k,) bool for pair k's (M_k, 4) rows) is
        True; pairs left empty are dropped."""
        k_all = range(len(self.pairs))
        rows = [keep(k, self.of_pair(k)) for k in k_all]
        return Matches.from_lists([tuple(p) for p in self.pairs],
                                  [self.of_pair(k)[r] for k, r in zip(k_all, rows)],
                                  [self.score[self.offsets[k]:self.offsets[k + 1]][r]
                                   for k, r in zip(k_all, rows)])

    def save(self, path: str | Path) -> None:
        """An .npz file, written through a temporary file (``write_atomic``)."""
        write_atomic(Path(path), lambda tmp: np.savez(
            tmp, pairs=self.pairs, offsets=self.offsets, xy=self.xy, score=self.score))

    @staticmethod
    def load(path: str | Path) -> "Matches":
        with np.load(path) as z:
            return Matches(z["pairs"], z["offsets"], z["xy"], z["score"])


def long_range_pairs(n_frames: int, min_gap: int, max_pairs: int) -> list[tuple[int, int]]:
    """Frame pairs (i, j), j - i >= min_gap, evenly thinned to at most ``max_pairs``."""
    pairs = [(i, j) for i in range(n_frames) for j in range(i + min_gap, n_frames)]
    if len(pairs) > max_pairs > 0:
        idx = np.linspace(0, len(pairs) - 1, max_pairs).round().astype(int)
        pairs = [pairs[k] for k in np.unique(idx)]
    return pairs


def thin_by_spacing(xy: np.ndarray, score: np.ndarray, spacing: float) -> np.ndarray:
    """Indices of matches kept so that no two kept ones share a ``spacing`` cell in the first
    frame (the best-scoring one of each cell wins)."""
    if len(xy) == 0 or spacing <= 0:
        return np.arange(len(xy))
    cells = np.floor(xy[:, :2] / spacing).astype(np.int64)
    order = np.argsort(-score, kind="stable")
    _, first = np.unique(cells[order], axis=0, return_index=True)
    return np.sort(order[first])


def sift_features(gray: np.ndarray, n_features: int) -> tuple[np.ndarray, np.ndarray]:
    """SIFT keypoints (N, 2) (x, y) and descriptors (N, 128) float32 of a uint8 frame."""
    sift = cv2.SIFT_create(nfeatures=n_features)
    kps, desc = sift.detectAndCompute(gray, None)
    if desc is None:
        return np.zeros((0, 2), np.float32), np.zeros((0, 128), np.float32)
    return np.asarray([k.pt for k in kps], np.float32), desc.astype(np.float32)


def orb_features(gray: np.ndarray, n_features: int) -> tuple[np.ndarray, np.ndarray]:
    """ORB keypoints (N, 2) (x, y) and descriptors (N, 256) float32 of 0/1 bits, so that the
    squared L2 distance of two descriptors is their Hamming distance."""
    orb = cv2.ORB_create(nfeatures=n_features)
    kps, desc = orb.detectAndCompute(gray, None)
    if desc is None:
        return np.zeros((0, 2), np.float32), np.zeros((0, 256), np.float32)
    return (np.asarray([k.pt for k in kps], np.float32),
            np.unpackbits(desc, axis=1).astype(np.float32))


KEYPOINTS = {"sift": sift_features, "orb": orb_features}


def mutual_ratio_matches(desc_a: np.ndarray, desc_b: np.ndarray, ratio: float
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mutual nearest neighbours passing Lowe's ratio test in both directions.

    Returns indices into a, indices into b, and a score 1 - d1/d2 in [0, 1].
    """
    if len(desc_a) < 2 or len(desc_b) < 2:
        e = np.zeros(0, np.int64)
        return e, e, np.zeros(0, np.float32)
    d2 = np.maximum((desc_a ** 2).sum(1)[:, None] + (desc_b ** 2).sum(1)[None]
                    - 2 * desc_a @ desc_b.T, 0)
    ab = d2.argmin(1)
    ba = d2.argmin(0)
    ia = np.arange(len(desc_a))
    mutual = ba[ab] == ia
    # the two smallest distances of each row and column, without sorting: the minimum,
    # then the minimum with the first masked out
    ib = np.arange(len(desc_b))
    first_ab, first_ba = d2[ia, ab], d2[ba, ib]
    d2[ia, ab] = np.inf
    second_ab = d2.min(1)
    d2[ia, ab] = first_ab
    d2[ba, ib] = np.inf
    second_ba = d2.min(0)
    s_ab = np.sqrt(np.stack([first_ab, second_ab], 1))
    s_ba = np.sqrt(np.stack([first_ba, second_ba], 1))
    r_ab = s_ab[:, 0] / np.maximum(s_ab[:, 1], 1e-9)
    r_ba = s_ba[ab, 0] / np.maximum(s_ba[ab, 1], 1e-9)
    keep = mutual & (r_ab < ratio) & (r_ba < ratio)
    return ia[keep], ab[keep], (1 - np.maximum(r_ab, r_ba)[keep]).astype(np.float32)


def sift_matches(gray_frames: np.ndarray, pairs: list[tuple[int, int]], n_features: int,
                 ratio: float, min_spacing: float, detector: str = "sift") -> Matches:
    """Keypoint long-term matches (``detector`` sift or orb) for the given frame pairs of
    (T, H, W) uint8 frames."""
    needed = sorted({f for p in pairs for f in p})
    feats = {f: KEYPOINTS[detector](gray_frames[f], n_features) for f in needed}
    per_pair, scores = [], []
    for i, j in pairs:
        (pa, da), (pb, db) = feats[i], feats[j]
        ia, ib, sc = mutual_ratio_matches(da, db, ratio)
        xy = np.concatenate([pa[ia], pb[ib]], axis=1) if len(ia) else np.zeros((0, 4))
        keep = thin_by_spacing(xy, sc, min_spacing)
        per_pair.append(xy[keep])
        scores.append(sc[keep])
    return Matches.from_lists(pairs, per_pair, scores)

