"""The learned priors (RAFT, ZoeDepth / Depth Anything, DINOv2) on tiny random models, loaded
from local folders through the code users call, with the hub switched off."""

import numpy as np
import pytest

from data_prep.dino import DinoFeatures, token_grid
from data_prep.learned_depth import DepthModel
from data_prep.raft_flow import load_raft, raft_flow
from ompp.errors import OmppInputError
from tiny_models import save_depth_model, save_dinov2, save_raft_small


@pytest.fixture(autouse=True)
def offline(monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setenv("TRANSFORMERS_OFFLINE", "1")


@pytest.fixture(scope="module")
def raft_file(tmp_path_factory):
    return save_raft_small(tmp_path_factory.mktemp("raft") / "raft_small.pth")


def frames(h, w, n=2, seed=0):
    return np.random.default_rng(seed).integers(0, 256, (n, h, w, 3), dtype=np.uint8)


def test_raft_loads_a_state_dict_and_returns_flow_at_any_size(raft_file):
    model = load_raft(raft_file)  # auto: the file only fits raft_small
    a, b = frames(37, 45)  # not multiples of RAFT's stride 8
    flow = raft_flow(model, a, b, iterations=3)
    assert flow.shape == (37, 45, 2) and flow.dtype == np.float32 and np.isfinite(flow).all()
    assert np.array_equal(flow, raft_flow(model, a, b, iterations=3))


def test_raft_with_a_zero_flow_head_gives_zero_flow_through_padding_and_upscaling(tmp_path):
    model = load_raft(save_raft_small(tmp_path / "zero.pth", zero_flow=True), variant="small")
    for h, w in ((37, 45), (130, 141)):  # upscaled and padded; padded only
        a, b = frames(h, w)
        assert np.array_equal(raft_flow(model, a, b, iterations=2), np.zeros((h, w, 2), np.float32))


def test_raft_refuses_wrong_files(raft_file, tmp_path):
    with pytest.raises(OmppInputError, match="expected a weights file"):
        load_raft(tmp_path / "missing.pth")
    with pytest.raises(OmppInputError, match="found a folder"):
        load_raft(tmp_path)
    bad = tmp_path / "bad.pth"
    bad.write_text("not a state dict")
    with pytest.raises(OmppInputError, match="could not read it"):
        load_raft(bad)
    with pytest.raises(OmppInputError, match="fits no torchvision RAFT"):
        load_raft(raft_file, variant="large")
    with pytest.raises(OmppInputError, match="needs local weights"):
        load_raft(None)


@pytest.mark.parametrize("kind", ["zoedepth", "depth-anything"])
def test_depth_models_load_from_a_folder_and_give_positive_depth(kind, tmp_path):
    net = DepthModel(kind, save_depth_model(kind, tmp_path / kind))
    d = net(frames(40, 66, n=1)[0])
    assert d.shape == (40, 66) and d.dtype == np.float32
    assert np.isfinite(d).all() and (d > 0).all()


def test_depth_model_refuses_wrong_folders(tmp_path):
    with pytest.raises(OmppInputError, match="expected a model folder"):
        DepthModel("zoedepth", tmp_path / "none")
    with pytest.raises(OmppInputError, match="expected config.json"):
        DepthModel("zoedepth", tmp_path)
    folder = save_depth_model("zoedepth", tmp_path / "z")
    (folder / "preprocessor_config.json").unlink()
    with pytest.raises(OmppInputError, match="preprocessor_config.json"):
        DepthModel("zoedepth", folder)
    with pytest.raises(OmppInputError, match="expected one of"):
        DepthModel("midas", folder)
    with pytest.raises(OmppInputError, match="expected a 'depth_anything' model"):
        DepthModel("depth-anything", folder)


def test_dinov2_feature_maps_at_any_size(tmp_path):
    net = DinoFeatures(save_dinov2(tmp_path / "dino"), max_side=None)
    f = net(frames(50, 71, n=1)[0])
    assert f.shape == (4, 5, 32) and np.isfinite(f).all()  # 50/14 -> 4 rows, 71/14 -> 5 cols
    # the release's 480x854 gives its 34x61 token grid
    assert token_grid(854, 480, 14, 854) == (61, 34)
    assert token_grid(1708, 960, 14, 854) == (61, 34)


def test_dinov2_refuses_a_depth_folder(tmp_path):
    folder = save_depth_model("depth-anything", tmp_path / "da")
    with pytest.raises(OmppInputError, match="expected a 'dinov2' model"):
        DinoFeatures(folder)


def test_all_three_learned_priors_end_to_end_through_the_cli(tmp_path, capsys):
    """``ompp track --flow-weights --depth-weights --dino-weights`` on tiny random models:
    every stage runs (features, RAFT flows with the appearance check, learned depth with its
    validity mask, DINOv2 matches) and tracks come out, with no network. RAFT's flow head is
    zeroed: a random one gives no cycle-consistent flow to fit."""
    from data_prep.scene import Scene
    from data_prep.synthetic import SyntheticSpec, make_video
    from ompp.cli import main
    v = make_video(SyntheticSpec(width=80, height=56, n_frames=12, n_tracks=20, seed=2))
    folder = v.save(tmp_path / "video") / "frames"
    q = tmp_path / "q.csv"
    q.write_text("0, 10, 12\n11, 40.5, 20\n")
    work = tmp_path / "work"
    args = ["track", str(folder), "--queries", str(q), "--out", str(tmp_path / "t.npz"),
            "--preset", "tiny", "--work", str(work), "--device", "cpu",
            "--flow-weights", str(save_raft_small(tmp_path / "raft.pth", zero_flow=True)),
            "--depth", "depth-anything", "--depth-weights",
            str(save_depth_model("depth-anything", tmp_path / "da")),
            "--dino-weights", str(save_dinov2(tmp_path / "dino"))]
    rc = main(args)
    out = capsys.readouterr()
    assert rc == 0, out.err
    z = np.load(tmp_path / "t.npz")
    assert z["tracks"].shape == (2, 12, 2) and np.isfinite(z["tracks"]).all()
    scene = Scene(work / "scene")
    assert scene.features(0) is not None and scene.features(0).shape[-1] == 32
    assert scene.depth_valid() is not None and scene.depth_valid().shape == (12, 56, 80)
    assert "raft flows" in out.out and "depth: depth-anything" in out.out
    assert "(dinov2)" in out.out


@pytest.mark.parametrize("flags, expected", [
    (["--dino-weights", "{tmp}/nowhere"], "expected a model folder at --dino-weights"),
    (["--matches", "dinov2"], "DINOv2 matches needs local weights: give --dino-weights"),
    (["--flow", "raft"], "RAFT flow needs local weights: give --flow-weights"),
    (["--flow-weights", "{tmp}"], "expected a weights file at --flow-weights"),
    (["--depth", "zoedepth"], "zoedepth depth needs local weights: give --depth-weights"),
    (["--depth-weights", "{tmp}/q.csv"], "expected a model folder at --depth-weights"),
])
def test_cli_names_a_missing_or_wrong_weights_path(tmp_path, capsys, flags, expected):
    """Checked before any frame is read; needs no learned extra."""
    from ompp.cli import main
    (tmp_path / "q.csv").write_text("0, 1, 1\n")
    rc = main(["track", str(tmp_path), "--queries", str(tmp_path / "q.csv"), "--out",
               str(tmp_path / "t.npz")] + [f.format(tmp=tmp_path) for f in flags])
    err = capsys.readouterr().err
    assert rc == 2 and expected in err, err
