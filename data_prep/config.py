"""Preparation settings: one frozen dataclass per cached stage of ``data_prep/prepare.py``,
composed into ``PrepConfig``.

A stage's cache key is the fingerprint of its whole config plus its inputs' keys, so a
field added to a stage's dataclass can never be left out of that stage's key. The stages
and what each reads:

- ``video`` (the frames stage): the working size, and the frame height at which every
  pixel threshold below holds; every later stage depends on it.
- ``features``: dense descriptor maps (dense SIFT or DINOv2), for the feature-map matchers
  and the flow appearance checks; which descriptor is the matcher's choice
  (``matches.method``).
- ``flow`` and ``chain`` (together the flow stage): direct flows with their checks, and
  flows chained through consecutive frames, kept as correspondence pools.
- ``depth``: the depth prior and, for learned depth, its validity mask.
- ``matches``: long-term matches and their filters.

Learned models' settings (weights paths, variants, input sizes) sit beside the stage that
runs the model. Pixel thresholds are given at ``video.reference_height`` rows and scale with
the frame height (``ompp.common.units``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from data_prep.ranges import (COUNT_MAX, PIXELS_MAX, WEIGHT_MAX, Range, above, at_least,
                              check_fields)
from ompp.common.errors import OmppInputError
from ompp.common.units import REFERENCE_HEIGHT


DINO_MODEL = "facebook/dinov2-small"
"""The Hugging Face model DINOv2 matches load when ``features.dino_weights`` is None:
ViT-S/14, the release's DINOv2."""
DEPTH_MODEL_IDS = {"zoedepth": "Intel/zoedepth-kitti",
                   "depth-anything": "depth-anything/Depth-Anything-V2-Metric-Outdoor-Small-hf"}
"""The Hugging Face models a learned depth prior loads when ``depth.weights`` is None:
ZoeDepth's KITTI model (the release's ``ZoeD_K``) and the small outdoor metric Depth
Anything V2."""


@dataclass(frozen=True)
class MatchFilterConfig:
    """The paper's filters for long-term matches between dense feature maps (appendix B;
    ``data_prep/match_filters.py``). Positions and radii are in feature-map patches."""

    SECTION = "prep.matches.*_filters"
    RANGES = dict(
        mutual_min_cos=at_least(-1.0, 1.0), background_theta=at_least(-1.0, 1.0),
        background_max_similar=at_least(1, COUNT_MAX),
        background_map_patches=at_least(0, COUNT_MAX), local_radius=at_least(0, 1000),
        local_low=Range(), local_high=Range(),   # sums of cosines: any finite number
        sparsity_neighbours=at_least(0, 1000), sparsity_radius=at_least(0.0, PIXELS_MAX),
        sparsity_rounds=at_least(0, 100), density_radius_px=at_least(0.0, PIXELS_MAX))
    """Valid values of the numeric fields (``data_prep/ranges.py``)."""

    def __post_init__(self):
        check_fields(self)
        if self.local_low > self.local_high:
            raise OmppInputError(f"config field '{self.SECTION}.local_low' ({self.local_low}) "
                                 f"must not exceed local_high ({self.local_high})")

    mutual_min_cos: float = 0.75
    """theta_m: a mutual-maximum match needs a cosine above this."""
    background_theta: float = 0.55
    """theta_s: patches of the same frame above this cosine count as similar ..."""
    background_max_similar: int = 100
    """N_s: ... and a patch with this many similar ones or more is background, on a map of
    ``background_map_patches`` patches."""
    background_map_patches: int = 2074
    """The map size at which N_s holds: the release's 34 x 61 DINOv2 patches of a 480x854
    frame. On a map of P patches the count is N_s x P / this (at least 1): the same share of
    a frame whatever its size or stride (a 320x240 frame has 374 patches); 0: N_s as is."""
    local_radius: int = 5
    """The local noise filter sums cosines over a window of this radius (0 turns it off)..."""
    local_window: Literal["release", "paper"] = "release"
    """... "release": offsets -r .. r-1 (10 x 10 for r = 5, the release's slice with
    exclusive ends); "paper": the centred (2 r + 1)^2 window (11 x 11)."""
    local_low: float = 30.0
    """theta_l: summed local similarity must exceed this (noise below) ..."""
    local_high: float = 100.0
    """... and stay below this (flat, featureless texture above)."""
    sparsity_neighbours: int = 2
    """A match is kept only if this many nearest other matches ..."""
    sparsity_radius: float = 4.0
    """... lie closer than this many patches (Euclidean) in both frames ..."""
    sparsity_rounds: int = 2
    """... applied this many times."""
    density_radius_px: float = 32.0
    """Last, the sparsity filter once more in pixels (at ``reference_height``): a match stays
    when its ``sparsity_neighbours`` nearest matches lie within this distance in both frames
    (release ``sparse_filter(mindist=32)``; it removes isolated matches, it does not thin)."""


@dataclass(frozen=True)
class VideoConfig:
    """The frames stage: the working frames every later stage reads."""

    SECTION = "prep.video"
    RANGES = dict(max_side=at_least(16, PIXELS_MAX),
                  reference_height=at_least(1, PIXELS_MAX))
    """Valid values of the numeric fields (``data_prep/ranges.py``)."""

    def __post_init__(self):
        check_fields(self)

    max_side: int | None = None
    """Resize frames so that their longer side is at most this (None: keep the input size).
    Tracks are converted back to input pixels at the boundary."""
    reference_height: int = REFERENCE_HEIGHT
    """Frame height at which the preparation's pixel thresholds and spacings hold; they
    scale with height."""


@dataclass(frozen=True)
class FeatureConfig:
    """The features stage: dense descriptor maps, made when ``matches.method`` is
    ``dense-sift`` or ``dinov2``; they also feed the flow appearance checks."""

    SECTION = "prep.features"
    RANGES = dict(stride=at_least(1, 1000),
                  dino_max_side=at_least(14, PIXELS_MAX))
    """Valid values of the numeric fields (``data_prep/ranges.py``)."""

    def __post_init__(self):
        check_fields(self)

    stride: int = 14
    """Grid step in pixels of the dense SIFT map (14, DINOv2's patch size)."""
    dino_weights: str | None = None
    """DINOv2: a local folder saved by transformers' ``save_pretrained`` (``Dinov2Model``)
    or a Hugging Face model id (through its cache); None: ``DINO_MODEL``."""
    dino_max_side: int | None = 854
    """DINOv2 input: the frame scaled so its longer side is at most this, each side rounded
    to whole patches (854x480 gives the release's 61x34 tokens)."""


@dataclass(frozen=True)
class FlowConfig:
    """The flow stage's direct flows: estimator, checks, and the pools kept per pair."""

    SECTION = "prep.flow"
    RANGES = dict(
        raft_iterations=at_least(1, 1000), dis_finest_scale=at_least(0, 10),
        min_height=at_least(0, PIXELS_MAX), max_gap=at_least(1, 10_000),
        cycle_threshold_px=above(0.0, PIXELS_MAX), appearance_min_gap=at_least(1, 10_000),
        appearance_min_cos=at_least(-1.0, 1.0), reliable_max_gap=at_least(0, 10_000),
        reliable_single_px=above(0.0, PIXELS_MAX), reliable_double_px=above(0.0, PIXELS_MAX),
        pool_points=at_least(1, COUNT_MAX), pool_seed=at_least(0, 2**32 - 1),
        patch_min_ncc=at_least(-1.0, 1.0), patch_min_gap=at_least(1, 10_000),
        patch_radius_px=above(0.0, PIXELS_MAX))
    """Valid values of the numeric fields (``data_prep/ranges.py``)."""

    def __post_init__(self):
        check_fields(self)

    method: Literal["dis", "raft"] = "dis"
    """Optical flow estimator: ``dis`` (OpenCV's weight-free DIS flow) or ``raft``
    (torchvision's RAFT from ``weights``, the paper's)."""
    weights: str | None = None
    """RAFT: a local state-dict file of torchvision's ``raft_large`` or ``raft_small``; None:
    torchvision's released weights through the torch hub cache
    (``data_prep.raft_flow.released_weights``)."""
    raft_variant: Literal["auto", "large", "small"] = "auto"
    """RAFT architecture; ``auto`` takes whichever one the weights file fits."""
    raft_iterations: int = 20
    """RAFT refinement iterations (release 20)."""
    dis_preset: Literal["ultrafast", "fast", "medium"] = "medium"
    """OpenCV DIS preset."""
    dis_finest_scale: int | None = None
    """The finest pyramid level DIS estimates (0: full resolution; None: the preset's, 1
    for MEDIUM, a flow at half resolution upsampled). Full resolution costs about 4x the
    flow's time and cuts wrong vectors that pass the cycle check on fast motion
    (benchmarks/results/long_videos/measurements.md, by flow_error_on_truth.py)."""
    min_height: int = 0
    """DIS runs on frames upscaled to at least this height (0: never); its patches have a
    fixed size in pixels, so small frames get blurred motion boundaries."""
    max_gap: int = 12
    """Flows are computed for every ordered pair of frames at most this far apart."""
    cycle_threshold_px: float = 3.0
    """Forward-backward error below which a flow vector is kept, at ``reference_height``."""
    appearance_min_gap: int = 3
    """Flows of at least this gap must also agree in appearance (needs feature maps: matches
    ``dinov2`` or ``dense-sift``)..."""
    appearance_min_cos: float = 0.0
    """... feature cosine between a pixel and its flow target above this (release 0)."""
    reliable_max_gap: int = 0
    """"Occluded but reliable" flow for gaps up to this (release 2; 0: off): a pixel whose
    single cycle fails by more than ``reliable_single_px`` but whose double cycle (there,
    back, there again) closes within ``reliable_double_px`` lands on the occluder in the
    other frame; it supervises the pixel position only, not depth."""
    reliable_single_px: float = 4.5
    """Single-cycle error above which a pixel counts as occluded (at ``reference_height``)."""
    reliable_double_px: float = 3.0
    """Double-cycle error below which its flow is still reliable (at ``reference_height``)."""
    pool_points: int | None = 16_384
    """Correspondences kept per frame pair (a uniform sample of its trusted pixels; None:
    all). The scene folder keeps these pools instead of dense flow fields (which it keeps
    for consecutive frames only); a fit should draw about as many points per pair as a pool
    holds: the ``cpu`` preset draws about 16k per pair of a 32-frame clip."""
    pool_seed: int = 0
    """Seed of the pool samples (per pair, so pools do not depend on the order of work)."""
    patch_min_ncc: float = -1.0
    """Above -1: a correspondence of a pair at least ``patch_min_gap`` frames apart, direct
    or chained, is kept only where the colour patch around its source and the patch its
    flow carries to the other frame correlate at least this much
    (``data_prep.patch_check``): a test that does not share the flows' errors. -1: off."""
    patch_min_gap: int = 2
    """... from this gap on (consecutive flows keep their cycle check alone) ..."""
    patch_radius_px: float = 6.0
    """... with patches of 2 r + 1 pixels a side, r this many pixels at
    ``REFERENCE_HEIGHT`` rows."""


@dataclass(frozen=True)
class ChainConfig:
    """The flow stage's chained flows: consecutive cycle-consistent flows composed."""

    SECTION = "prep.chain"
    RANGES = dict(max_gap=at_least(0, 10_000),
                  rgb_threshold=at_least(0.0, 10.0), min_cos=at_least(-1.0, 1.0),
                  agree_px=at_least(0.0, PIXELS_MAX))
    """Valid values of the numeric fields (``data_prep/ranges.py``)."""

    def __post_init__(self):
        check_fields(self)

    max_gap: int = 0
    """Chain consecutive cycle-consistent flows up to this gap (0: off). Chained flows fill
    the pixels where a direct flow failed its check and give the gaps beyond
    ``flow.max_gap``; the direct flow wins where it is valid."""
    rgb_threshold: float = 0.3
    """A chained correspondence is dropped where its colour differs from the source pixel's
    by more than this (``rgb_metric`` of the RGB difference, colours in [0, 1])."""
    rgb_metric: Literal["l2", "mean-abs"] = "l2"
    """"l2" (release): the L2 norm of the RGB difference; "mean-abs": the mean absolute
    channel difference (ompp before issue 11, three times looser for a grey shift)."""
    restart: bool = True
    """True (release): at every gap the chain restarts from the direct flow wherever that is
    valid, so it survives a failed link. False: a chain ends at its first failed link.
    Measured: benchmarks/results/config_choices.md."""
    min_cos: float = 0.5
    """Chained flows stop where the feature cosine to the source pixel falls to this (release
    0.5; with feature maps only)."""
    agree_px: float = 0.0
    """Above 0: where a direct flow over more than one frame and the living chain of
    consecutive flows both reach a pixel but land more than this far apart (pixels at
    ``REFERENCE_HEIGHT`` rows), the pair is settled by ``on_disagree``; 0: the direct flow
    wins wherever it is valid (its own cycle check is then its only test). Off: the chain
    is wrong where the direct flow is (benchmarks/results/config_choices.md)."""
    on_disagree: Literal["chain", "drop", "confirm"] = "chain"
    """Where the two disagree (``agree_px``): take the chain's answer ("chain"), or neither
    ("drop"); "confirm" drops both there and also keeps a direct flow only where a living
    chain confirms it (where the chain died it cannot, and on fast motion 86% of such
    rows at the annotated points of bmx-trees were wrong: issue 40's note)."""


@dataclass(frozen=True)
class DepthPriorConfig:
    """The depth stage: the prior the depth maps start from and are pulled towards."""

    SECTION = "prep.depth"
    RANGES = dict(
        valid_neighbours=at_least(1, 10_000), valid_std=above(0.0, WEIGHT_MAX),
        valid_stride=at_least(1, 1000), constant_depth=above(0.0, WEIGHT_MAX),
        motion_near_depth=above(0.0, WEIGHT_MAX), motion_residual_px=above(0.0, PIXELS_MAX),
        motion_epipolar_px=at_least(0.0, PIXELS_MAX),
        motion_independent_depth=above(0.0, WEIGHT_MAX),
        motion_blur_px=at_least(0.0, PIXELS_MAX))
    """Valid values of the numeric fields (``data_prep/ranges.py``)."""

    def __post_init__(self):
        check_fields(self)

    method: Literal["constant", "motion", "zoedepth", "depth-anything"] = "constant"
    """Depth prior: weight-free ``constant`` or ``motion`` (pixels moving unlike the dominant
    homography are placed nearer; see data_prep/depth.py), or metric depth from a learned
    model in ``weights``: ``zoedepth`` (the paper's) or ``depth-anything``."""
    weights: str | None = None
    """Learned depth: a local folder saved by transformers' ``save_pretrained`` (model and
    image processor) or a Hugging Face model id (through its cache); None:
    ``DEPTH_MODEL_IDS[method]``."""
    valid_neighbours: int = 20
    """Depth validity (learned depth): statistical outlier removal on the back-projected
    points, with this many nearest neighbours (release 20) ..."""
    valid_std: float = 2.0
    """... dropping points whose mean neighbour distance exceeds the mean plus this many
    standard deviations (release 2.0)."""
    valid_stride: int = 2
    """Pixel stride of the point cloud for the outlier test (the mask is upsampled)."""
    constant_depth: float = 1.0
    """Depth of the constant prior, and of the dominant motion layer of the motion prior."""
    motion_near_depth: float = 0.7
    """Motion prior: depth given to pixels that move unlike the dominant motion."""
    motion_residual_px: float = 3.0
    """Motion prior: departure from the dominant homography (at ``reference_height``) that
    marks a pixel as moving on its own; also the RANSAC threshold."""
    motion_epipolar_px: float = 0.0
    """Motion prior: flow that departs by more than this (at ``reference_height``) from the
    dominant epipolar geometry as well as from the homography is moving on its own and goes
    to ``motion_independent_depth``; parallax of static scenery does not (0: off)."""
    motion_independent_depth: float = 0.5
    """Motion prior: depth given to pixels that fit neither the homography nor the epipolar
    geometry (used when ``motion_epipolar_px`` > 0)."""
    motion_blur_px: float = 8.0
    """Motion prior: Gaussian smoothing of the moving-layer mask (at ``reference_height``)."""

    def learned(self) -> bool:
        """A learned model's metric depth (from ``weights``), not a weight-free prior."""
        return self.method in ("zoedepth", "depth-anything")


@dataclass(frozen=True)
class MatchConfig:
    """The matches stage: long-term matches between frames far apart, and their filters."""

    SECTION = "prep.matches"
    RANGES = dict(
        min_gap=at_least(1, 10_000), max_pairs=at_least(0, COUNT_MAX),
        max_pairs_frames=at_least(0, 10_000), sift_features=at_least(1, COUNT_MAX),
        ratio=above(0.0, 1.0), min_spacing_px=at_least(0.0, PIXELS_MAX),
        depth_valid_erode_px=at_least(0.0, PIXELS_MAX), min_patch_ncc=at_least(-1.0, 1.0),
        patch_radius_px=above(0.0, PIXELS_MAX))
    """Valid values of the numeric fields (``data_prep/ranges.py``)."""

    def __post_init__(self):
        check_fields(self)

    method: Literal["sift", "orb", "dense-sift", "dinov2", "none"] = "sift"
    """Long-term matches: ``sift`` (keypoints, mutual nearest neighbours and the ratio
    test), ``orb`` (the same with ORB keypoints and Hamming distance), ``dense-sift`` (a
    dense SIFT feature map through the paper's DINOv2 filter chain, ``match_filters``),
    ``dinov2`` (DINOv2 patch tokens from ``features.dino_weights`` through that chain, the
    paper's), or ``none``. The dense feature maps also feed the flow appearance
    checks."""
    min_gap: int = 10
    """Long-term matches are searched between frames at least this far apart."""
    max_pairs: int = 400
    """At most this many long-term frame pairs (evenly subsampled) are matched."""
    max_pairs_frames: int = 0
    """0: ``max_pairs`` whatever the video's length. N > 0: ``max_pairs`` per N frames of
    a video longer than N, so that a long video keeps the pairs per frame of a short one
    (a fixed 200 pairs spread over 80-100 frames left each frame a third of the matches)."""
    sift_features: int = 2000
    """Keypoints per frame for SIFT (or ORB) matching."""
    ratio: float = 0.8
    """Lowe's ratio test threshold for SIFT matches."""
    min_spacing_px: float = 4.0
    """SIFT / ORB matches of one pair closer than this (in the first frame, at
    ``reference_height``) are thinned to the best one (duplicates of one keypoint).
    Measured: benchmarks/results/config_choices.md."""
    depth_valid_erode_px: float = 3.0
    """Long-term matches must lie this far inside the depth-validity mask (at
    ``reference_height``; learned depth only)."""
    min_patch_ncc: float = -1.0
    """Above -1: a match is kept only where the colour patches around its two ends
    correlate at least this much (``data_prep.patch_check``). -1: off."""
    patch_radius_px: float = 6.0
    """... patches of 2 r + 1 pixels a side, r this many at ``reference_height``."""
    dino_filters: MatchFilterConfig = field(default_factory=MatchFilterConfig)
    """The paper's filters for DINOv2 tokens (the release's thresholds)."""
    dense_filters: MatchFilterConfig = field(
        default_factory=lambda: MatchFilterConfig(local_radius=0))
    """The paper's filters (release thresholds) for the dense SIFT maps, without the local
    noise filter: its thresholds suit DINOv2 tokens, which vary smoothly between patches,
    while dense SIFT descriptors of neighbouring cells are nearly orthogonal (summed local
    cosine about 1 on fine texture), so every match failed it."""


@dataclass(frozen=True)
class PrepConfig:
    """Turning a video into the inputs of the optimisation (``data_prep``): one config per
    cached stage."""

    SECTION = "prep"
    RANGES = dict()
    """Valid values of the numeric fields (``data_prep/ranges.py``)."""

    def __post_init__(self):
        check_fields(self)

    video: VideoConfig = field(default_factory=VideoConfig)
    features: FeatureConfig = field(default_factory=FeatureConfig)
    flow: FlowConfig = field(default_factory=FlowConfig)
    chain: ChainConfig = field(default_factory=ChainConfig)
    depth: DepthPriorConfig = field(default_factory=DepthPriorConfig)
    matches: MatchConfig = field(default_factory=MatchConfig)

    def match_pairs(self, n_frames: int) -> int:
        """The most long-term frame pairs matched in a video of ``n_frames`` frames."""
        m = self.matches
        if m.max_pairs_frames <= 0 or n_frames <= m.max_pairs_frames:
            return m.max_pairs
        return round(m.max_pairs * n_frames / m.max_pairs_frames)

    def uses_features(self) -> bool:
        """The matcher works on dense feature maps, which then also serve the flow checks."""
        return self.matches.method in ("dense-sift", "dinov2")
