"""Configuration: frozen, documented dataclasses and the named presets.

Every constant of the paper or the authors' release lives here as a named field; the code
reads fields, never literals. The CLI and the notebooks build the same objects, usually via
``preset(name)`` followed by ``dataclasses.replace`` or ``with_ablation``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from typing import Literal

from ompp.errors import OmppInputError
from ompp.units import REFERENCE_HEIGHT


@dataclass(frozen=True)
class MatchFilterConfig:
    """The paper's filters for long-term matches between dense feature maps (appendix B;
    ``data_prep/match_filters.py``). Positions and radii are in feature-map patches."""

    mutual_min_cos: float = 0.75
    """theta_m: a mutual-maximum match needs a cosine above this."""
    background_theta: float = 0.55
    """theta_s: patches of the same frame above this cosine count as similar ..."""
    background_max_similar: int = 100
    """N_s: ... and a patch with this many similar ones or more is background."""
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
class PrepConfig:
    """Turning a video into the inputs of the optimisation (``data_prep``)."""

    max_side: int | None = None
    """Resize frames so that their longer side is at most this (None: keep the input size).
    Tracks are converted back to input pixels at the boundary."""
    flow_method: Literal["dis", "raft"] = "dis"
    """Optical flow estimator: ``dis`` (OpenCV's weight-free DIS flow) or ``raft``
    (torchvision's RAFT from ``flow_weights``, the paper's)."""
    flow_weights: str | None = None
    """RAFT: a local state-dict file of torchvision's ``raft_large`` or ``raft_small``."""
    raft_variant: Literal["auto", "large", "small"] = "auto"
    """RAFT architecture; ``auto`` takes whichever one the weights file fits."""
    raft_iterations: int = 20
    """RAFT refinement iterations (release 20)."""
    dis_preset: Literal["ultrafast", "fast", "medium"] = "medium"
    """OpenCV DIS preset."""
    flow_min_height: int = 0
    """DIS runs on frames upscaled to at least this height (0: never); its patches have a
    fixed size in pixels, so small frames get blurred motion boundaries."""
    flow_max_gap: int = 12
    """Flows are computed for every ordered pair of frames at most this far apart."""
    chain_max_gap: int = 0
    """Chain consecutive cycle-consistent flows up to this gap (0: off). Chained flows fill
    the pixels where a direct flow failed its check and give the gaps beyond
    ``flow_max_gap``; the direct flow wins where it is valid."""
    chain_rgb_threshold: float = 0.3
    """A chained correspondence is dropped where its colour differs from the source pixel's
    by more than this (``chain_rgb_metric`` of the RGB difference, colours in [0, 1])."""
    chain_rgb_metric: Literal["l2", "mean-abs"] = "l2"
    """"l2" (release): the L2 norm of the RGB difference; "mean-abs": the mean absolute
    channel difference (ompp before issue 11, three times looser for a grey shift)."""
    chain_restart: bool = True
    """True (release): at every gap the chain restarts from the direct flow wherever that is
    valid, so it survives a failed link. False: a chain ends at its first failed link.
    With the L2 colour check, on the 10 dev clips at 600 steps: 52.47 AJ against 53.21 for
    the old chains, a difference carried by bmx-trees alone (+6.6, a clip that swings 11-26
    AJ between settings at 600 steps): the release's way kept."""
    cycle_threshold_px: float = 3.0
    """Forward-backward error below which a flow vector is kept, at ``reference_height``."""
    appearance_min_gap: int = 3
    """Flows of at least this gap must also agree in appearance (needs feature maps: matches
    ``dinov2`` or ``dense-sift``)..."""
    appearance_min_cos: float = 0.0
    """... feature cosine between a pixel and its flow target above this (release 0)."""
    chain_min_cos: float = 0.5
    """Chained flows stop where the feature cosine to the source pixel falls to this (release
    0.5; with feature maps only)."""
    reliable_max_gap: int = 0
    """"Occluded but reliable" flow for gaps up to this (release 2; 0: off): a pixel whose
    single cycle fails by more than ``reliable_single_px`` but whose double cycle (there,
    back, there again) closes within ``reliable_double_px`` lands on the occluder in the
    other frame; it supervises the pixel position only, not depth."""
    reliable_single_px: float = 4.5
    """Single-cycle error above which a pixel counts as occluded (at ``reference_height``)."""
    reliable_double_px: float = 3.0
    """Double-cycle error below which its flow is still reliable (at ``reference_height``)."""
    reference_height: int = REFERENCE_HEIGHT
    """Frame height at which the pixel thresholds and spacings hold; they scale with height."""
    pool_points: int | None = 16_384
    """Correspondences kept per frame pair (a uniform sample of its trusted pixels; None:
    all). The scene folder keeps these pools instead of dense flow fields (which it keeps
    for consecutive frames only); a fit should draw about as many points per pair as a pool
    holds: the ``cpu`` preset draws about 16k per pair of a 32-frame clip."""
    pool_seed: int = 0
    """Seed of the pool samples (per pair, so pools do not depend on the order of work)."""
    depth_prior: Literal["constant", "motion", "zoedepth", "depth-anything"] = "constant"
    """Depth prior: weight-free ``constant`` or ``motion`` (pixels moving unlike the dominant
    homography are placed nearer; see data_prep/depth.py), or metric depth from a learned
    model in ``depth_weights``: ``zoedepth`` (the paper's) or ``depth-anything``."""
    depth_weights: str | None = None
    """Learned depth: a local folder saved by transformers' ``save_pretrained`` (model and
    image processor)."""
    depth_valid_neighbours: int = 20
    """Depth validity (learned depth): statistical outlier removal on the back-projected
    points, with this many nearest neighbours (release 20) ..."""
    depth_valid_std: float = 2.0
    """... dropping points whose mean neighbour distance exceeds the mean plus this many
    standard deviations (release 2.0)."""
    depth_valid_stride: int = 2
    """Pixel stride of the point cloud for the outlier test (the mask is upsampled)."""
    depth_valid_erode_px: float = 3.0
    """Long-term matches must lie this far inside the depth-validity mask (at
    ``reference_height``)."""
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
    matches: Literal["sift", "orb", "dense-sift", "dinov2", "none"] = "sift"
    """Long-term matches: ``sift`` (keypoints, mutual nearest neighbours and the ratio
    test), ``orb`` (the same with ORB keypoints and Hamming distance), ``dense-sift`` (a
    dense SIFT feature map through the paper's DINOv2 filter chain, ``match_filters``),
    ``dinov2`` (DINOv2 patch tokens from ``dino_weights`` through that chain, the
    paper's), or ``none``. The dense feature maps also feed the flow appearance
    checks."""
    dino_weights: str | None = None
    """DINOv2: a local folder saved by transformers' ``save_pretrained`` (``Dinov2Model``)."""
    dino_max_side: int | None = 854
    """DINOv2 input: the frame scaled so its longer side is at most this, each side rounded
    to whole patches (854x480 gives the release's 61x34 tokens)."""
    dino_filters: MatchFilterConfig = field(default_factory=MatchFilterConfig)
    """The paper's filters for DINOv2 tokens (the release's thresholds)."""
    dense_stride: int = 14
    """Grid step in pixels of the dense descriptor map (14, DINOv2's patch size)."""
    match_min_gap: int = 10
    """Long-term matches are searched between frames at least this far apart."""
    match_max_pairs: int = 400
    """At most this many long-term frame pairs (evenly subsampled) are matched."""
    sift_features: int = 2000
    """Keypoints per frame for SIFT (or ORB) matching."""
    match_ratio: float = 0.8
    """Lowe's ratio test threshold for SIFT matches."""
    dense_filters: MatchFilterConfig = field(
        default_factory=lambda: MatchFilterConfig(local_radius=0))
    """The paper's filters (release thresholds) for the dense SIFT maps, without the local
    noise filter: its thresholds suit DINOv2 tokens, which vary smoothly between patches,
    while dense SIFT descriptors of neighbouring cells are nearly orthogonal (summed local
    cosine about 1 on fine texture), so every match failed it."""
    match_min_spacing_px: float = 4.0
    """SIFT / ORB matches of one pair closer than this (in the first frame, at
    ``reference_height``) are thinned to the best one (duplicates of one keypoint). Thinning
    SIFT matches to 32 px cost blackswan 13 AJ points (53.2 -> 40.4)."""


@dataclass(frozen=True)
class GridConfig:
    """Multi-resolution temporal (1-D) and spatial (2-D) latent feature grids."""

    temporal_divisor: int = 20
    """Temporal base resolution is ``T // temporal_divisor`` (at least 1)."""
    temporal_multipliers: tuple[int, ...] = (1, 5, 13)
    """Temporal resolutions are the base times these (release: T//20, 5*(T//20), 13*(T//20))."""
    temporal_channels: int = 16
    """Channels of each temporal grid."""
    spatial_resolutions: tuple[int, ...] = (12, 96)
    """Side of each 2-D spatial grid (one set per coupling block)."""
    spatial_channels: int = 32
    """Channels of each spatial grid."""
    min_resolution: int = 2
    """No grid is coarser than this (the release breaks for T < 20)."""
    temporal_init_std: float = 1e-3
    """Temporal grids start as ``randn * temporal_init_std``."""
    spatial_init_std: float = 1e-4
    """Spatial grids start as ``randn * spatial_init_std``."""


@dataclass(frozen=True)
class DeformConfig:
    """The invertible deformation network between each frame and the canonical space."""

    block: Literal["cadex++", "affine"] = "cadex++"
    """``cadex++``: piecewise-linear coupling with local latent grids (the paper);
    ``affine``: OmniMotion-style ``z' = k z + b`` from a global MLP (the "No CaDeX++" ablation)."""
    n_blocks: int = 6
    """Number of coupling blocks; masks come from two concatenated permutations of (x, y, z)."""
    hidden: tuple[int, ...] = (56, 28)
    """Hidden widths of each block's tiny MLP (release 112 -> 56 -> 28 -> 10)."""
    n_control: int = 4
    """Inner control points B of the piecewise-linear map (half left, half right of 0)."""
    min_increment: float = 1e-3
    """Added to every knot increment so that no piece degenerates and the inverse stays exact."""
    max_slope: float = 2.0
    """Outer slopes are ``max_slope * sigmoid(.)`` (release: 2*k, in (0, 2))."""
    leaky_slope: float = 0.01
    """Negative slope of the LeakyReLU between MLP layers."""
    init_output_scale: float = 1e-2
    """The last MLP layer starts with weights scaled by this and zero bias, so that a fresh
    block is close to the identity (sigmoid(0) = 0.5 gives knots at +-0.5, +-1, slopes 1)."""
    affine_hidden: tuple[int, ...] = (128, 128)
    """Hidden widths of the global MLP of the affine block."""
    affine_max_log_scale: float = 2.0
    """The affine block's scale is ``exp(affine_max_log_scale * tanh(.))``."""
    impl: Literal["fast", "reference"] = "fast"
    """How the CaDeX++ stack is computed (the same function and parameters either way; see
    ``ompp/bijections.py``): ``fast`` (fused first layer, hand-written backward passes) or
    ``reference`` (the direct transcription, kept to measure against). The affine block has
    one implementation."""


@dataclass(frozen=True)
class CameraConfig:
    """Fixed pinhole camera and the scene-bound normalisation."""

    fov_deg: float = 40.0
    """Horizontal field of view: ``f = W / (2 tan(fov / 2))``."""
    scene_bound_fraction: float = 0.8
    """Scene bound per axis: median +- fraction * smaller half-range of the initial points."""


@dataclass(frozen=True)
class DepthConfig:
    """Per-frame optimisable depth maps."""

    map_scale: float = 0.3
    """Maps are stored at this fraction of the working image resolution (release 0.3)."""
    optimise: bool = True
    """Whether the depth maps are optimised (False freezes them at the prior)."""
    values: Literal["log", "linear"] = "log"
    """What is optimised: log-depth (ompp; depth stays positive, and a step changes depth
    in proportion to it) or linear depth (the release). Kept ours: on the 10 dev clips at
    600 steps, log + bilinear 52.47 AJ, the release's linear + nearest 50.90."""
    sampling: Literal["bilinear", "nearest"] = "bilinear"
    """Maps area-downsampled from the prior and read bilinearly (ompp), or
    nearest-neighbour resized and read (the release)."""


@dataclass(frozen=True)
class LossConfig:
    """Weights of the loss terms."""

    w_pixel: float = 1.0
    """Weight of the L1 pixel position loss."""
    w_depth: float = 100.0
    """lambda_d: |z of the mapped point - optimised depth at the target| (release x100)."""
    w_depth_prior: float = 1.0
    """Weight of the L1 distance of the optimised depth to the prior (part of lambda_reg)."""
    w_depth_grad: float = 1.0
    """Weight of the L2 distance of depth gradients to the prior's (part of lambda_reg)."""
    longterm_schedule: tuple[tuple[int, float], ...] = ((0, 1.0), (1000, 0.1), (2000, 0.01))
    """(from step, weight) of the long-term term (release: 1, then 0.1, then 0.01)."""
    longterm_outlier_step: int = 2000
    """From this step on, long-term matches with error above factor x median are dropped."""
    longterm_outlier_factor: float = 2.0
    """Factor of the median error above which a long-term match is an outlier."""
    mask_invalid: bool = True
    """As the release: predictions nearer the camera plane than ``min_depth`` (|z|, behind
    the camera included) or projected outside the frame by more than ``mask_padding_px``
    leave the pixel term (and, at the camera plane, the depth term); the bounded
    ``outlier`` term pulls them back.
    False: every prediction counts (z clamped at 1e-6), as before; one point behind the
    camera then gives a ~1e8 px term that swamps the batch. On the 10 dev clips at 600
    steps neutral (52.47 AJ against 52.48 without): kept for the bounded loss."""
    min_depth: float = 1e-2
    """|z| below which a prediction is masked (release 1e-2), camera depth units."""
    mask_padding_px: float = 0.0
    """Pixels past the frame edge a prediction may land and still count (release 0)."""
    w_supervise: float = 1.0
    """Weight of the pixel term of tracks from another tracker given as supervision, a part
    of its own beside the flow and long-term parts (appendix C of the paper)."""
    w_outlier: float = 1.0
    """Weight of the outlier term: for masked predictions, the L1 distance in camera space
    between the predicted point and the target lifted with its (detached) optimised depth,
    times focal / target depth (about pixels near the target, but no division by the
    prediction's own z, so it stays bounded). The release computes but does not use one."""
    separate_means: bool = True
    """As the release: the flow and long-term terms are averaged over their own
    correspondences, then weighted (``longterm_schedule``). False: one weighted mean over
    the pooled batch, where the long-term share follows how many matches a batch drew.
    On the 10 dev clips at 600 steps 52.47 AJ against 52.72 pooled (within run-to-run
    noise): the release's way kept."""
    hard_weight_max: float = 0.0
    """0: plain L1 (the paper). Above 0, each correspondence is weighted by its own error over
    the batch's median error, clipped to [1 / hard_weight_max, hard_weight_max]: a minority
    motion (a foreground object) then pulls as hard as the dominant one."""


@dataclass(frozen=True)
class TrainConfig:
    """Test-time optimisation."""

    iterations: int = 22_000
    """Optimisation steps."""
    pairs_per_batch: int = 96
    """Frame pairs per step."""
    points_per_pair: int = 1024
    """Correspondences per frame pair."""
    batch_layout: Literal["stacked", "split"] = "stacked"
    """"stacked" (release): ``pairs_per_batch`` flow pairs x ``points_per_pair``, plus
    ``longterm_pairs`` long-term pairs x b points, b the smallest match count of any
    long-term pair (at least ``longterm_min_points``). "split": one budget of
    ``pairs_per_batch`` pairs, ``longterm_fraction`` of them long-term, each of up to
    ``points_per_pair`` matches (ompp before issue 11). On the 10 dev clips at 600 steps
    "stacked" 52.47 AJ, "split" (32 pairs) 51.23."""
    longterm_pairs: int = 96
    """Long-term pairs per step in the "stacked" layout (release 96)."""
    longterm_min_points: int = 4
    """Smallest b of the "stacked" layout (release 4)."""
    longterm_max_points: int = 1024
    """Largest b of the "stacked" layout. The release has no cap, but its filtered DINOv2
    matches number tens per pair; SIFT gives hundreds (blackswan: at least 304 per pair),
    which would make the long-term batch as large as the flow batch."""
    longterm_fraction: float = 0.5
    """"split" layout: fraction of the pairs that come from long-term matches."""
    sample_replace: bool = False
    """False (release): a pair's points are drawn without replacement, with probability
    proportional to 1 / sqrt(count + 1). True: with replacement (13-43% duplicates). On
    the 10 dev clips at 600 steps 52.47 AJ without, 52.20 with."""
    lr_deform: float = 3e-3
    """Adam learning rate of the deformation network and its grids."""
    lr_depth: float = 5e-3
    """Adam learning rate of the depth maps."""
    lr_step: int = 5000
    """StepLR period in steps."""
    lr_gamma: float = 0.33
    """StepLR factor."""
    supervise_pairs: int = 32
    """With tracks from another tracker as supervision (``ompp track --supervise``): frame
    pairs per step drawn from them, beside the flow and long-term pairs."""
    supervise_points: int = 256
    """... and points per such pair (tracks visible in both frames)."""
    depth_grad_clip: float = 10.0
    """Gradient-norm clipping of the depth maps (release 10)."""
    deform_grad_clip: float = 0.0
    """Gradient-norm clipping of the deformation network and its grids (0: none, as in the
    release). Its gradient norm differs by 60x between clips (median 1.4 on breakdance,
    82 on libby at the cpu preset), so one threshold clips some clips often and others
    never."""
    pair_sigma: float = 10.0
    """Flow partner frames are drawn with Gaussian weights of this sigma (frames)."""
    pair_flat_gaps: int = 4
    """Gaps 1..pair_flat_gaps are equally likely (release 4)."""
    pair_max_gap: int = 12
    """Largest gap of a flow pair used for fitting."""
    pair_weight_span: float = 12.0
    """Pair weight is ``cos((gap - 1) / pair_weight_span * pi / 3)``."""
    curriculum_start: int = 20
    """The curriculum starts with this many central frames."""
    curriculum_grow: int = 20
    """... and grows by this many frames ..."""
    curriculum_every: int = 100
    """... every this many steps."""
    seed: int = 1234
    """Random seed of initialisation and sampling."""
    checkpoint_every: int = 500
    """Steps between checkpoints in the work folder (0: by time only)."""
    checkpoint_seconds: float = 60.0
    """Also a checkpoint when this many seconds passed since the last one (0: by steps
    only), so a kill never loses more than a minute of fitting."""
    max_bad_steps: int = 20
    """Consecutive skipped steps (non-finite loss or gradient) after which fitting stops
    with an error."""
    rollback_after: int = 5
    """Consecutive skipped steps after which the model and optimiser return to the last
    good state (kept in memory every ``rollback_every`` steps)."""
    rollback_every: int = 100
    """Steps between in-memory copies of the last good state."""


RUN_CONTROL_FIELDS = ("checkpoint_every", "checkpoint_seconds", "max_bad_steps",
                      "rollback_after", "rollback_every")
"""TrainConfig fields that steer how a fit is run and saved, not what it computes: they
are left out of the fit's fingerprint, so changing them keeps its checkpoints."""


@dataclass(frozen=True)
class InferenceConfig:
    """Tracking queries with a fitted model."""

    occlusion: Literal["depth", "cycle", "depth+cycle", "depth&cycle", "none"] = "depth"
    """How visibility is decided besides leaving the image: the paper's depth test, the
    weight-free cycle test, either of them (``depth+cycle``: occluded if either says so),
    both (``depth&cycle``: occluded only if both say so), or none."""
    depth_test: Literal["absolute", "relative"] = "absolute"
    """The depth test's margin: ``absolute`` (``eps_d`` camera depth units, the release's),
    or ``relative`` (``eps_rel`` of the surface's depth): depth maps of unknown scale, as
    the weight-free motion prior's, give an absolute margin no meaning."""
    eps_d: float = 0.02
    """Depth-test threshold at evaluation, in camera depth units (those of the depth maps:
    metres for a metric prior), as the release (0.02)."""
    eps_rel: float = 0.05
    """Relative depth test: occluded when the point lies behind the surface at its pixel
    by more than this fraction of that surface's depth."""
    cycle_threshold_px: float = 8.0
    """Cycle test: occluded when the round trip misses the query by more than this, at
    ``reference_height``."""
    reference_height: int = REFERENCE_HEIGHT
    """Frame height at which ``cycle_threshold_px`` holds."""
    cycle_median_frames: int = 1
    """Tracking: the round trip's miss is the running median over this many frames (odd; 1:
    none) before the threshold, so a one-frame miss does not flip a track to occluded."""
    batch_points: int = 65_536
    """Points mapped at once during inference."""
    stream_queries: int = 16_384
    """When tracks stream to a file (``ompp track --dense``): queries tracked, then written,
    at a time, so that memory holds one such chunk of tracks, not all of them."""


@dataclass(frozen=True)
class LogConfig:
    """Rerun recordings (``ompp.rerun_log``); scalars are logged every step."""

    every: int = 100
    """Steps between snapshots of depth maps, occlusion and tracks (0: none during fitting)."""
    track_points: int = 64
    """Query points (a grid on the first frame) whose tracks the snapshots show."""
    occlusion_grid: int = 32
    """Columns of the grid of middle-frame points whose predicted occlusion is logged."""
    trail_frames: int = 8
    """Frames of track history drawn as a trail."""
    final_tracks: int = 200
    """At most this many of the final tracks are logged (evenly chosen)."""
    jpeg_quality: int = 75
    """JPEG quality of the logged frames."""
    max_side: int = 480
    """Images are logged at most this large (longer side, pixels); tracks are scaled alike."""
    depth_max_side: int = 128
    """Depth maps (prior and snapshots) are logged at most this large: 16-bit depth has no
    image compression in Rerun; at 128x72 a 32-frame snapshot is 0.59 MB before LZ4."""
    flush_seconds: float = 10.0
    """A file recording batches rows this long before writing a chunk."""


@dataclass(frozen=True)
class TrackerConfig:
    """Everything that defines a run."""

    name: str = "custom"
    prep: PrepConfig = field(default_factory=PrepConfig)
    grids: GridConfig = field(default_factory=GridConfig)
    deform: DeformConfig = field(default_factory=DeformConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    depth: DepthConfig = field(default_factory=DepthConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    inference: InferenceConfig = field(default_factory=InferenceConfig)
    log: LogConfig = field(default_factory=LogConfig)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def as_text(self) -> str:
        """Every field as a line ``section.field = value`` (the form ``--set`` takes), the
        preset's name first: what a recording stores to say how it was made."""
        lines = [f"# preset {self.name}"]
        for f in dataclasses.fields(self):
            sub = getattr(self, f.name)
            if dataclasses.is_dataclass(sub):
                lines += [f"{f.name}.{g.name} = {getattr(sub, g.name)!r}"
                          for g in dataclasses.fields(sub)]
        return "\n".join(lines) + "\n"

    def fingerprint(self, *parts: str) -> str:
        """Short hash of the named sub-configs (all when none): keys the on-disk caches."""
        d = self.to_dict()
        if parts:
            d = {p: d[p] for p in parts}
        blob = json.dumps(d, sort_keys=True, default=str).encode()
        return hashlib.sha1(blob).hexdigest()[:12]


def paper() -> TrackerConfig:
    """The authors' release values (22k steps of 96 pairs x 1,024 points, flows up to 16
    frames apart plus chaining, occluded-but-reliable flow for gaps under 3, the depth
    test, every trusted pixel of every pair kept: 22k steps draw hundreds of thousands of
    points per pair). GPU-sized. With ``flow_weights``, ``depth_weights`` and
    ``dino_weights`` (RAFT, ZoeDepth, DINOv2) it is the release's pipeline; without them
    its weight-free inputs."""
    return TrackerConfig(name="paper", prep=PrepConfig(flow_max_gap=16, chain_max_gap=16,
                                                       reliable_max_gap=2, pool_points=None))


def cpu() -> TrackerConfig:
    """Best accuracy within a few minutes on one CPU core (measured choices, see the issue
    notes): frames at most 854 px wide, direct DIS flows (on frames upscaled to at least 480
    rows) up to 8 frames apart chained up to 12, the weight-free three-layer motion depth
    prior, 2,400 steps of 32 pairs x 512 points, half of them long-term (larger batches
    cost less per point on a CPU; with the fast path 2,400 steps take the time 1,200 took
    before, and AJ still rose from 1,200 to 2,400 on the curve of
    docs/fit_speed_aj_vs_time.png), the release's step-based schedules scaled to the
    shorter run, and occlusion where both the relative depth test and the cycle test
    agree."""
    return TrackerConfig(
        name="cpu",
        # ours, not the release's, for items 1, 2, 3, 5 and 7 of issue 11: together the
        # release's ways measured 56.31 AJ on the 10 dev clips at 2,400 steps, ours 59.18
        prep=PrepConfig(max_side=854, flow_max_gap=8, chain_max_gap=12, match_max_pairs=200,
                        sift_features=1500, depth_prior="motion", motion_epipolar_px=1.5,
                        flow_min_height=480, chain_restart=False, chain_rgb_metric="mean-abs"),
        loss=LossConfig(longterm_schedule=((0, 1.0), (480, 0.1), (960, 0.01)),
                        longterm_outlier_step=960, mask_invalid=False, separate_means=False),
        train=TrainConfig(iterations=2400, pairs_per_batch=32, points_per_pair=512,
                          batch_layout="split", sample_replace=True,
                          lr_step=1600, pair_max_gap=12, curriculum_every=24,
                          checkpoint_every=200),
        # occluded only where the point lies behind its pixel's surface (by 5% of that
        # surface's depth: the motion prior has no scale) and that surface maps elsewhere.
        # On the 10 dev clips at 2,400 steps (issue 11), OA 82.0 -> 88.5 against 87.7 for
        # always-visible, AJ 59.18 -> 58.13; the most AJ (cycle test at 16 px with a
        # 3-frame median, 59.36) stays below always-visible on OA (84.2)
        inference=InferenceConfig(occlusion="depth&cycle", depth_test="relative",
                                  eps_rel=0.05, cycle_threshold_px=16.0),
        # a snapshot every 200 steps: 12 in a fit, which keeps a 32-frame recording within
        # its 10 MiB budget (each snapshot holds every frame's depth map)
        log=LogConfig(every=200),
    )


def tiny() -> TrackerConfig:
    """Seconds-long settings for tests and smoke runs; not for accuracy."""
    base = cpu()
    return dataclasses.replace(
        base, name="tiny",
        prep=dataclasses.replace(base.prep, max_side=160, flow_max_gap=3, chain_max_gap=4,
                                 sift_features=300, match_max_pairs=20, flow_min_height=0),
        grids=dataclasses.replace(base.grids, spatial_resolutions=(8, 24)),
        train=dataclasses.replace(base.train, iterations=60, pairs_per_batch=8,
                                  points_per_pair=64, checkpoint_every=20, lr_step=1000,
                                  curriculum_every=10),
    )


PRESETS = {"paper": paper, "cpu": cpu, "tiny": tiny}

ABLATIONS = ("full", "no-depth", "no-longterm", "no-cadex")


def preset(name: str) -> TrackerConfig:
    """The named preset (``paper``, ``cpu`` or ``tiny``)."""
    if name not in PRESETS:
        raise OmppInputError(f"unknown preset {name!r}: expected one of {sorted(PRESETS)}")
    return PRESETS[name]()


def choices(section: type, name: str) -> list[str]:
    """The values a ``Literal`` field of a config dataclass admits (``choices(PrepConfig,
    "flow_method")`` -> ["dis", "raft"]): the CLI's choices, written once, in the config."""
    import typing
    hint = typing.get_type_hints(section)[name]
    values = typing.get_args(hint)
    if typing.get_origin(hint) is not Literal or not values:
        raise TypeError(f"{section.__name__}.{name} is not a Literal field")
    return list(values)


def with_ablation(cfg: TrackerConfig, ablation: str) -> TrackerConfig:
    """The paper's ablations as configuration changes.

    ``no-depth``: constant depth, depth maps frozen, depth losses off;
    ``no-longterm``: no long-term matches; ``no-cadex``: affine coupling blocks.
    """
    if ablation not in ABLATIONS:
        raise OmppInputError(f"unknown ablation {ablation!r}: expected one of {ABLATIONS}")
    r = dataclasses.replace
    if ablation == "no-depth":
        return r(cfg, prep=r(cfg.prep, depth_prior="constant"),
                 depth=r(cfg.depth, optimise=False),
                 loss=r(cfg.loss, w_depth=0.0, w_depth_prior=0.0, w_depth_grad=0.0))
    if ablation == "no-longterm":
        return r(cfg, prep=r(cfg.prep, matches="none"), train=r(cfg.train, longterm_fraction=0.0,
                                                             longterm_pairs=0))
    if ablation == "no-cadex":
        return r(cfg, deform=r(cfg.deform, block="affine"))
    return cfg


def with_priors(cfg: TrackerConfig, flow: str | None = None, flow_weights: str | None = None,
                depth: str | None = None, depth_weights: str | None = None,
                matches: str | None = None, dino_weights: str | None = None) -> TrackerConfig:
    """The config with the named inputs (None: keep the preset's); a weights path implies its
    model (``flow_weights`` alone means RAFT). Paths are checked here, before any work."""
    from data_prep.weights import pretrained_folder, weights_file
    p = cfg.prep
    flow = flow or ("raft" if flow_weights else p.flow_method)
    depth = depth or ("zoedepth" if depth_weights else p.depth_prior)
    matches = matches or ("dinov2" if dino_weights else p.matches)
    p = dataclasses.replace(p, flow_method=flow, flow_weights=flow_weights or p.flow_weights,
                            depth_prior=depth, depth_weights=depth_weights or p.depth_weights,
                            matches=matches, dino_weights=dino_weights or p.dino_weights)
    if p.flow_method == "raft":
        p = dataclasses.replace(p, flow_weights=str(weights_file(p.flow_weights, "RAFT flow",
                                                                 "--flow-weights").resolve()))
    if p.depth_prior in ("zoedepth", "depth-anything"):
        p = dataclasses.replace(p, depth_weights=str(pretrained_folder(
            p.depth_weights, f"{p.depth_prior} depth", "--depth-weights").resolve()))
    if p.matches == "dinov2":
        p = dataclasses.replace(p, dino_weights=str(pretrained_folder(
            p.dino_weights, "DINOv2 matches", "--dino-weights").resolve()))
    return dataclasses.replace(cfg, prep=p)


def with_seed(cfg: TrackerConfig, seed: int | None) -> TrackerConfig:
    if seed is None:
        return cfg
    return dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, seed=seed))


def occlusion_fallback(cfg: TrackerConfig) -> tuple[TrackerConfig, str | None]:
    """Under a constant depth prior (the ``paper`` preset without depth weights) every
    surface starts at one depth, so the depth test finds no occluder and calls every point
    visible. Such a config gets the cycle test instead; returns it and a one-line note (None
    when nothing changed)."""
    occ = cfg.inference.occlusion
    if cfg.prep.depth_prior != "constant" or "depth" not in occ:
        return cfg, None
    new = dataclasses.replace(cfg, inference=dataclasses.replace(cfg.inference,
                                                                 occlusion="cycle"))
    return new, (f"[config] a constant depth prior gives the {occ!r} occlusion test no "
                 "occluders: using the cycle test (give depth weights, e.g. --depth-weights, "
                 "for the paper's depth test)")


def with_iterations(cfg: TrackerConfig, iterations: int) -> TrackerConfig:
    """The config fitted for ``iterations`` steps with every step-based schedule (learning
    rate steps, long-term weight schedule and outlier start, curriculum growth) scaled by
    the same factor, so that a shorter or longer fit keeps the preset's proportions."""
    if iterations < 1:
        raise OmppInputError(f"iterations: expected at least 1, found {iterations}")
    f = iterations / cfg.train.iterations
    r = dataclasses.replace

    def scaled(n: int) -> int:
        return max(1, round(n * f))

    return r(cfg, train=r(cfg.train, iterations=iterations, lr_step=scaled(cfg.train.lr_step),
                          curriculum_every=scaled(cfg.train.curriculum_every)),
             loss=r(cfg.loss, longterm_schedule=tuple((0 if s == 0 else scaled(s), w)
                                                      for s, w in cfg.loss.longterm_schedule),
                    longterm_outlier_step=scaled(cfg.loss.longterm_outlier_step)))


def with_fields(cfg: TrackerConfig, values: dict[str, object]) -> TrackerConfig:
    """The config with fields named ``"section.field"`` replaced, e.g.
    ``{"train.lr_deform": 1e-3, "grids.spatial_resolutions": (8, 64)}``; the notebooks'
    controls and experiments build their configs this way. Names and value types are
    checked: a typo is an error, not a silently ignored setting."""
    sections: dict[str, dict[str, object]] = {}
    for name, value in values.items():
        section, _, key = name.partition(".")
        sub = getattr(cfg, section, None) if key else None
        if not dataclasses.is_dataclass(sub):
            raise OmppInputError(f"config field {name!r}: expected 'section.field' with a "
                                 f"section of {[f.name for f in dataclasses.fields(cfg)]}")
        if key not in {f.name for f in dataclasses.fields(sub)}:
            raise OmppInputError(f"config field {name!r}: {section} has no field {key!r}; "
                                 f"expected one of {[f.name for f in dataclasses.fields(sub)]}")
        old = getattr(sub, key)
        optional = "None" in str(next(f.type for f in dataclasses.fields(sub) if f.name == key))
        if value is None and optional:
            sections.setdefault(section, {})[key] = None
            continue
        if isinstance(old, bool) != isinstance(value, bool) or (
                isinstance(old, (int, float)) and not isinstance(old, bool)
                and not isinstance(value, (int, float))) or (
                isinstance(old, tuple) and not isinstance(value, (tuple, list))):
            raise OmppInputError(f"config field {name!r}: expected a value like {old!r}, "
                                 f"found {value!r}")
        if isinstance(old, int) and not isinstance(old, bool) and isinstance(value, float):
            if value != int(value):
                raise OmppInputError(f"config field {name!r}: expected an integer, found "
                                     f"{value!r}")
            value = int(value)
        if isinstance(value, list):
            value = tuple(value)
        sections.setdefault(section, {})[key] = value
    return dataclasses.replace(cfg, **{s: dataclasses.replace(getattr(cfg, s), **kv)
                                       for s, kv in sections.items()})
