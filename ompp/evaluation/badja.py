"""BADJA-style joint tracks: long videos with hand-annotated joints every few frames
(``../shared/data/badja_dev``), loaded and scored by its README's protocol.

A clip folder holds ``frames/`` and ``badja.npz``: ``frame_idx`` (F,) annotated frames,
``joints_xy`` (F, J, 2) joint positions (x, y) in frame pixels, ``visible`` (F, J) bool,
``seg_area`` (F,) object mask area in pixels, ``n_frames``. Occlusion is not scored: a joint
that is not annotated is not necessarily hidden.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from data_prep.video import list_frames, read_frame
from ompp.common.errors import OmppInputError
from ompp.evaluation.metrics import THRESHOLDS, to_tapvid_raster

BADJA_FILE = "badja.npz"
PCK_FACTOR = 0.2
"""delta_seg: a prediction is correct within this factor x sqrt(object area) pixels."""


@dataclass(frozen=True)
class JointVideo:
    name: str
    frames_dir: Path
    frame_idx: np.ndarray   # (F,) int annotated frames
    joints: np.ndarray      # (F, J, 2) float64 (x, y) pixels
    visible: np.ndarray     # (F, J) bool
    seg_area: np.ndarray    # (F,) float64 pixels
    n_frames: int
    width: int
    height: int

    def first(self, n: int | None) -> "JointVideo":
        """The video cut to its first ``n`` frames, with the joints annotated there (None,
        or ``n`` at least ``n_frames``: the whole video)."""
        if n is None or n >= self.n_frames:
            return self
        keep = self.frame_idx < n
        return dataclasses.replace(self, frame_idx=self.frame_idx[keep],
                                   joints=self.joints[keep], visible=self.visible[keep],
                                   seg_area=self.seg_area[keep], n_frames=n)


def is_joint_video(folder: str | Path) -> bool:
    return (Path(folder) / BADJA_FILE).exists() and (Path(folder) / "frames").is_dir()


def load_joint_video(folder: str | Path) -> JointVideo:
    folder = Path(folder)
    if not is_joint_video(folder):
        raise OmppInputError(f"{str(folder)!r} is not a joint-annotated video: expected "
                             f"frames/ and {BADJA_FILE}")
    frames = list_frames(folder / "frames")
    first = read_frame(frames[0])
    try:
        with np.load(folder / BADJA_FILE) as z:
            v = JointVideo(folder.name, folder / "frames", z["frame_idx"].astype(np.int64),
                           z["joints_xy"].astype(np.float64), z["visible"].astype(bool),
                           z["seg_area"].astype(np.float64), int(z["n_frames"]),
                           first.shape[1], first.shape[0])
    except Exception as e:  # noqa: BLE001 - a damaged .npz raises many kinds
        raise OmppInputError(f"{str(folder / BADJA_FILE)!r} does not load ({type(e).__name__}: "
                             f"{str(e)[:80]}): expected an .npz with frame_idx, joints_xy, "
                             "visible, seg_area and n_frames") from None
    if v.frame_idx.ndim != 1 or v.joints.ndim != 3:
        raise OmppInputError(f"{v.name}: {BADJA_FILE}: expected frame_idx (F,) and joints_xy "
                             f"(F, J, 2), found {v.frame_idx.shape} and {v.joints.shape}")
    f = len(v.frame_idx)
    if v.joints.shape[:1] != (f,) or v.joints.shape[2:] != (2,) or \
            v.visible.shape != v.joints.shape[:2] or v.seg_area.shape != (f,):
        raise OmppInputError(f"{v.name}: inconsistent {BADJA_FILE} shapes: frame_idx {f}, "
                             f"joints {v.joints.shape}, visible {v.visible.shape}, seg_area "
                             f"{v.seg_area.shape}")
    if len(frames) != v.n_frames or (v.frame_idx >= v.n_frames).any():
        raise OmppInputError(f"{v.name}: {BADJA_FILE} says {v.n_frames} frames, annotated up "
                             f"to {int(v.frame_idx.max())}; frames/ holds {len(frames)}")
    return v


def joint_queries(v: JointVideo) -> tuple[np.ndarray, np.ndarray]:
    """Each joint at its first annotated frame where it is visible: queries (Q, 3) rows
    (t, x, y) and the (Q,) joint index of each."""
    rows, joints = [], []
    for j in range(v.visible.shape[1]):
        seen = np.flatnonzero(v.visible[:, j])
        if len(seen):
            a = seen[0]
            rows.append((v.frame_idx[a], *v.joints[a, j]))
            joints.append(j)
    if not rows:
        raise OmppInputError(f"{v.name}: no joint is visible in any annotated frame")
    return np.asarray(rows, np.float64), np.asarray(joints, np.int64)


def joint_truth(v: JointVideo, queries: np.ndarray, joints: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """The annotations as TAP-Vid-style truth for the queries of ``joint_queries``: (Q, T, 2)
    (x, y) pixels and (Q, T) bool "not scored" (True where the joint is not annotated as
    visible), so that per-point comparisons read joints and TAP-Vid tracks alike."""
    gt = np.zeros((len(queries), v.n_frames, 2), np.float64)
    hidden = np.ones((len(queries), v.n_frames), bool)
    for k, j in enumerate(joints):
        seen = v.visible[:, j]
        gt[k, v.frame_idx[seen]] = v.joints[seen, j]
        hidden[k, v.frame_idx[seen]] = False
    return gt, hidden


def joint_scores(v: JointVideo, queries: np.ndarray, joints: np.ndarray,
                 tracks: np.ndarray) -> dict[str, float]:
    """delta_seg (BADJA's PCK at 0.2 sqrt(area)) and delta_avg (TAP-Vid's thresholds at
    256x256) in percent over every annotated frame other than the query's where the joint
    is visible. tracks: (Q, T, 2) (x, y) pixels for the queries of ``joint_queries``."""
    if tracks.ndim != 3 or tracks.shape[:2] != (len(queries), v.n_frames):
        raise OmppInputError(f"tracks: expected ({len(queries)}, {v.n_frames}, 2), got "
                             f"{tracks.shape}")
    pred, gt, area = [], [], []
    for k, j in enumerate(joints):
        for a, t in enumerate(v.frame_idx):
            if v.visible[a, j] and t != int(queries[k, 0]):
                pred.append(tracks[k, t])
                gt.append(v.joints[a, j])
                area.append(v.seg_area[a])
    if not pred:
        raise OmppInputError(f"{v.name}: no visible joint outside its query frame: no score")
    pred, gt, area = np.asarray(pred), np.asarray(gt), np.asarray(area)
    err = np.linalg.norm(pred - gt, axis=1)
    d256 = np.linalg.norm(to_tapvid_raster(pred, v.width, v.height)
                          - to_tapvid_raster(gt, v.width, v.height), axis=1)
    return {"delta_seg": 100.0 * float((err < PCK_FACTOR * np.sqrt(area)).mean()),
            "delta_avg": 100.0 * float(np.mean([(d256 < t).mean() for t in THRESHOLDS])),
            "n_points": float(len(err))}
