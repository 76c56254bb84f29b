import dataclasses

import pytest

from ompp.common.errors import OmppInputError
from ompp.config import ABLATIONS, PRESETS, preset, with_ablation, with_fields


def test_presets_are_frozen_and_named():
    for name in PRESETS:
        cfg = preset(name)
        assert cfg.name == name
        with pytest.raises(dataclasses.FrozenInstanceError):
            cfg.train.iterations = 1


def test_paper_preset_holds_the_release_values():
    cfg = preset("paper")
    t = cfg.train
    assert (t.iterations, t.pairs_per_batch, t.points_per_pair) == (22000, 96, 1024)
    assert (cfg.train.lr_deform, cfg.train.lr_depth, cfg.train.lr_step) == (3e-3, 5e-3, 5000)
    assert cfg.grids.temporal_multipliers == (1, 5, 13)
    assert cfg.grids.spatial_resolutions == (12, 96)
    assert cfg.deform.n_blocks == 6 and cfg.deform.hidden == (56, 28) and cfg.deform.n_control == 4
    assert cfg.camera.fov_deg == 40 and cfg.depth.map_scale == 0.3 and cfg.inference.eps_d == 0.02
    p = cfg.prep
    assert (p.flow.max_gap, p.chain.max_gap, p.flow.reliable_max_gap, p.flow.raft_iterations) \
        == (16, 16, 2, 20)
    assert (p.flow.appearance_min_gap, p.flow.appearance_min_cos, p.chain.min_cos) == (
        3, 0.0, 0.5)
    assert (p.flow.reliable_single_px, p.flow.reliable_double_px,
            p.flow.cycle_threshold_px) == (4.5, 3.0, 3.0)
    assert (p.depth.valid_neighbours, p.depth.valid_std) == (20, 2.0)
    f = p.matches.dino_filters
    assert (f.mutual_min_cos, f.background_theta, f.background_max_similar) == (0.75, 0.55, 100)
    assert (f.local_radius, f.local_low, f.local_high, f.density_radius_px) == (
        5, 30.0, 100.0, 32.0)
    assert f.local_window == "release" and f.sparsity_radius == 4.0
    assert (f.sparsity_neighbours, f.sparsity_radius, f.sparsity_rounds) == (2, 4.0, 2)


def test_ablations():
    base = preset("cpu")
    nd = with_ablation(base, "no-depth")
    assert not nd.depth.optimise and nd.loss.w_depth == 0 and nd.loss.w_depth_grad == 0
    assert with_ablation(base, "no-longterm").train.longterm_fraction == 0
    assert with_ablation(base, "no-cadex").deform.block == "affine"
    assert with_ablation(base, "full") == base
    assert len({with_ablation(base, a).fingerprint() for a in ABLATIONS}) == len(ABLATIONS)


def test_unknown_names_are_errors():
    with pytest.raises(OmppInputError, match="unknown preset 'gpu'"):
        preset("gpu")
    with pytest.raises(OmppInputError, match="unknown ablation"):
        with_ablation(preset("cpu"), "no-flow")


def test_with_fields_replaces_named_fields_and_checks_them():
    from ompp.config import with_fields
    base = preset("cpu")
    cfg = with_fields(base, {"train.lr_deform": 1e-3, "train.iterations": 300.0,
                             "grids.spatial_resolutions": [8, 64]})
    assert cfg.train.lr_deform == 1e-3 and cfg.train.iterations == 300
    assert isinstance(cfg.train.iterations, int) and cfg.grids.spatial_resolutions == (8, 64)
    assert cfg.train.lr_depth == base.train.lr_depth and cfg.loss.w_depth == base.loss.w_depth
    with pytest.raises(OmppInputError, match="has no field 'lr_deformm'"):
        with_fields(base, {"train.lr_deformm": 1e-3})
    with pytest.raises(OmppInputError, match="the config has no field 'lr_deform'"):
        with_fields(base, {"lr_deform": 1e-3})
    with pytest.raises(OmppInputError, match="'prep.flow' is a section"):
        with_fields(base, {"prep.flow": 3})
    with pytest.raises(OmppInputError, match="prep.flow has no field 'gap'"):
        with_fields(base, {"prep.flow.gap": 3})
    with pytest.raises(OmppInputError, match="train.iterations is a value"):
        with_fields(base, {"train.iterations.x": 3})
    with pytest.raises(OmppInputError, match="expected a value like"):
        with_fields(base, {"train.lr_deform": "fast"})
    with pytest.raises(OmppInputError, match="expected an integer"):
        with_fields(base, {"train.iterations": 10.5})
    # None where the field allows it (int | None), not elsewhere
    assert with_fields(base, {"prep.flow.pool_points": None}).prep.flow.pool_points is None
    with pytest.raises(OmppInputError, match="expected a value like"):
        with_fields(base, {"train.iterations": None})


def test_train_iterations_means_one_thing_everywhere():
    """``--set train.iterations=N``, ``--iterations N``, ``with_fields`` and the notebooks'
    control all fit N steps with the step schedules scaled (``with_iterations``); a
    schedule field given in the same call is taken as given."""
    from ompp.cli import build_config, parser
    from ompp.config import with_fields, with_iterations
    pytest.importorskip("ipywidgets")
    from ompp.viz.widgets import FitControls
    base = preset("cpu")
    scaled = with_iterations(base, 600)
    assert scaled.train.lr_step != base.train.lr_step   # there is something to scale
    assert with_fields(base, {"train.iterations": 600}) == scaled
    by_set = build_config(parser().parse_args(["settings", "--set", "train.iterations=600"]))
    by_flag = build_config(parser().parse_args(["settings", "--iterations", "600"]))
    assert by_set == by_flag == scaled
    controls = FitControls(base, lambda cfg: cfg)
    controls.widgets["train.iterations"].value = 600
    by_widget = controls.config()
    assert (by_widget.train.iterations, by_widget.train.lr_step, by_widget.loss.longterm_schedule,
            by_widget.train.curriculum_every) == (600, scaled.train.lr_step,
                                                  scaled.loss.longterm_schedule,
                                                  scaled.train.curriculum_every)
    explicit = with_fields(base, {"train.iterations": 600, "train.lr_step": 7})
    assert explicit.train.lr_step == 7 and explicit.loss == scaled.loss


def test_with_fields_reaches_nested_stage_configs():
    from ompp.config import with_fields
    base = preset("cpu")
    cfg = with_fields(base, {"prep.flow.max_gap": 5, "prep.matches.dino_filters.local_radius": 3,
                             "train.iterations": 10})
    assert cfg.prep.flow.max_gap == 5 and cfg.prep.matches.dino_filters.local_radius == 3
    # everything else is untouched, the other filter config included
    assert cfg.prep.chain == base.prep.chain and cfg.prep.matches.dense_filters == \
        base.prep.matches.dense_filters and cfg.prep.flow.min_height == 480


def test_as_text_reads_back_into_the_same_config():
    import dataclasses
    from ompp.cli import parse_settings
    from ompp.config import TrackerConfig, with_fields
    for name in ("cpu", "paper", "tiny"):
        cfg = preset(name)
        lines = [ln for ln in cfg.as_text().splitlines() if not ln.startswith("#")]
        assert "prep.matches.dino_filters.local_window = 'release'" in lines
        settings = parse_settings([ln.replace(" = ", "=", 1) for ln in lines])
        assert with_fields(dataclasses.replace(TrackerConfig(), name=name), settings) == cfg


def test_with_iterations_scales_every_step_schedule():
    from ompp.config import with_iterations
    base = preset("cpu")   # 2,400 steps: lr step 1,600, long-term weight drops at 480, 960
    half = with_iterations(base, 600)
    assert half.train.iterations == 600 and half.train.lr_step == 400
    assert half.loss.longterm_schedule == ((0, 1.0), (120, 0.1), (240, 0.01))
    assert half.loss.longterm_outlier_step == 240 and half.train.curriculum_every == 6
    assert half.train.points_per_pair == base.train.points_per_pair
    assert with_iterations(base, 2400) == base
    with pytest.raises(OmppInputError, match="at least 1"):
        with_iterations(base, 0)


def test_cli_settings_are_parsed_as_literals():
    from ompp.cli import parse_settings
    assert parse_settings(["train.iterations=600", "grids.spatial_resolutions=(8, 64)",
                           "deform.impl=reference", "prep.video.max_side=None"]) == {
        "train.iterations": 600, "grids.spatial_resolutions": (8, 64),
        "deform.impl": "reference", "prep.video.max_side": None}
    with pytest.raises(OmppInputError, match="section.field=value"):
        parse_settings(["train.iterations"])


def test_constant_depth_falls_back_to_the_cycle_test():
    from ompp.config import occlusion_fallback, paper
    cfg, note = occlusion_fallback(paper())
    assert cfg.inference.occlusion == "cycle" and "cycle test" in note
    assert paper().inference.occlusion == "depth"
    cpu_cfg = preset("cpu")
    assert occlusion_fallback(cpu_cfg) == (cpu_cfg, None)
    # the cpu preset's "depth&cycle" would see nothing at all under constant depth
    flat, note = occlusion_fallback(with_fields(cpu_cfg, {"prep.depth.method": "constant"}))
    assert flat.inference.occlusion == "cycle" and "'depth&cycle'" in note
    metric = with_fields(paper(), {"prep.depth.method": "zoedepth"})
    assert occlusion_fallback(metric) == (metric, None)


def test_the_fallback_is_made_where_a_config_is_built_and_a_given_config_runs_as_it_is(
        capsys, tmp_path):
    from data_prep.synthetic import SyntheticSpec, make_video
    import ompp
    from ompp.cli import main
    from ompp.config import occlusion_warning, with_ablation
    assert with_ablation(preset("cpu"), "no-depth").inference.occlusion == "cycle"
    assert main(["settings", "--preset", "paper"]) == 0
    out = capsys.readouterr().out
    assert "cycle test" in out and "inference.occlusion = 'cycle'" in out
    # ... and --set, after it, wins
    assert main(["settings", "--preset", "paper", "--set", "inference.occlusion=depth"]) == 0
    assert "inference.occlusion = 'depth'" in capsys.readouterr().out
    flat = with_fields(preset("tiny"), {"prep.depth.method": "constant",
                                        "inference.occlusion": "depth"})
    assert occlusion_warning(flat) is not None and occlusion_warning(preset("cpu")) is None
    clip = make_video(SyntheticSpec(width=64, height=48, n_frames=5, n_tracks=4, seed=4))
    logs = []
    ompp.track(clip.frames, grid_size=3, config=flat, log=logs.append, work=tmp_path / "w")
    assert any("warning" in m and "'depth' occlusion test" in m for m in logs)
    assert not any("using the cycle test" in m for m in logs)      # no swap inside the run


def test_a_long_video_gets_the_budget_per_frame():
    from ompp.config import cpu, for_frames
    cfg = with_fields(cpu(), {"train.budget_frames": 32, "prep.matches.max_pairs_frames": 32,
                              "train.budget_short_power": 0.0})
    assert for_frames(cfg, 32) is cfg and for_frames(cfg, 20) is cfg
    long = for_frames(cfg, 80)
    assert long.train.iterations == round(cfg.train.iterations * 80 / 32)
    assert long.train.lr_step == round(cfg.train.lr_step * 2.5)
    assert long.loss.longterm_schedule[1][0] == round(cfg.loss.longterm_schedule[1][0] * 2.5)
    assert for_frames(long, 80) is long                 # scaling is done once
    assert cfg.prep.match_pairs(32) == cfg.prep.matches.max_pairs
    assert cfg.prep.match_pairs(96) == 3 * cfg.prep.matches.max_pairs
    fixed = with_fields(cpu(), {"train.budget_frames": 0, "prep.matches.max_pairs_frames": 0})
    assert for_frames(fixed, 100) is fixed and fixed.prep.match_pairs(96) == \
        fixed.prep.matches.max_pairs


def test_the_budget_curve_by_hand():
    from ompp.config import budget_line, budget_steps, cpu, for_frames
    t = with_fields(cpu(), {"train.budget_frames": 32, "train.iterations": 2400,
                            "train.budget_power": 0.5, "train.budget_short_power": 1.0,
                            "train.budget_min_iterations": 200}).train
    assert budget_steps(t, 32) == 2400
    assert budget_steps(t, 128) == 4800                 # 2400 * (128/32) ** 0.5
    assert budget_steps(t, 16) == 1200                  # 2400 * 16/32
    assert budget_steps(t, 2) == 200                    # 150, raised to the floor
    assert budget_line(t, 128) == "128 frames: 4800 steps (2400 x (128/32)^0.5, train.budget_*)"
    assert budget_line(t, 16) == "16 frames: 1200 steps (2400 x (16/32)^1, train.budget_*)"
    flat = dataclasses.replace(t, budget_short_power=0.0, budget_power=1.0)
    assert [budget_steps(flat, n) for n in (5, 32, 80)] == [2400, 2400, 6000]
    never_more = dataclasses.replace(t, budget_min_iterations=5000)
    assert budget_steps(never_more, 16) == 2400         # the floor never exceeds the budget
    assert budget_steps(dataclasses.replace(t, budget_frames=0), 500) == 2400
    cfg = with_fields(cpu(), {"train.budget_short_power": 1.0})
    short = for_frames(cfg, 8)
    assert short.train.iterations == 600 and short.train.lr_step == 400
    assert for_frames(short, 8) is short                # scaling is done once
    with pytest.raises(OmppInputError, match="budget_power"):
        with_fields(cpu(), {"train.budget_power": -1.0})
    # the cpu preset's own curve, as its docstring and docs/presets-and-settings.md say it
    assert [budget_steps(cpu().train, n) for n in (2, 5, 16, 32, 100)] == [
        300, 596, 1427, 2400, 7500]


@pytest.mark.parametrize("text, expected", [("true", True), ("True", True), ("yes", True),
                                            ("1", True), ("on", True), ("false", False),
                                            ("No", False), ("0", False), ("off", False)])
def test_booleans_are_read_as_files_and_shells_write_them(text, expected):
    from ompp.cli import parse_settings
    from ompp.config import with_fields
    cfg = with_fields(preset("tiny"), parse_settings([f"loss.mask_invalid={text}"]))
    assert cfg.loss.mask_invalid is expected


def test_a_word_that_is_no_boolean_is_refused_for_a_bool_field():
    from ompp.config import with_fields
    with pytest.raises(OmppInputError, match="expected true or false .* found 'maybe'"):
        with_fields(preset("tiny"), {"loss.mask_invalid": "maybe"})
    with pytest.raises(OmppInputError, match="expected true or false"):
        with_fields(preset("tiny"), {"loss.mask_invalid": 2})
