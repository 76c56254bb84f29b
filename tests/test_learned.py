"""The learned priors (RAFT, ZoeDepth / Depth Anything, DINOv2) on tiny random models, loaded
from local folders through the code users call, with the hub switched off."""

import numpy as np
import pytest

from data_prep.dino import DinoFeatures, token_grid
from data_prep.learned_depth import DepthModel
from data_prep.raft_flow import load_raft, raft_flow
from ompp.common.errors import OmppInputError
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



def test_raft_without_a_file_reads_torchvisions_weights_from_the_torch_hub_cache(
        raft_file, tmp_path, monkeypatch):
    import shutil

    import torch
    from torchvision.models.optical_flow import Raft_Small_Weights
    monkeypatch.setenv("OMPP_OFFLINE", "1")
    monkeypatch.setattr(torch.hub, "_hub_dir", str(tmp_path / "hub"))
    # offline with an empty cache: one line with the file, the place and the fallback
    with pytest.raises(OmppInputError) as e:
        load_raft(None, variant="small")
    url = Raft_Small_Weights.C_T_V2.url
    cached = tmp_path / "hub" / "checkpoints" / url.rsplit("/", 1)[1]
    assert url in str(e.value) and str(cached) in str(e.value)
    assert "--flow dis works without weights" in str(e.value)
    # the cache holding (here: a tiny stand-in for) the released file: loaded, no network
    cached.parent.mkdir(parents=True)
    shutil.copy(raft_file, cached)
    model = load_raft(None, variant="small")
    assert raft_flow(model, *frames(64, 96)).shape == (64, 96, 2)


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
    (["--flow-weights", "{tmp}"], "expected a weights file at --flow-weights"),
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


HUB_CACHE_CHECK = """
import sys
from data_prep.dino import DinoFeatures
from data_prep.learned_depth import DepthModel
from ompp.common.errors import OmppInputError
import numpy as np
f = DinoFeatures("ompp-test/tiny-dinov2", max_side=None)
print("dino", f(np.zeros((28, 42, 3), np.uint8)).shape)
d = DepthModel("zoedepth", "ompp-test/tiny-zoedepth")
print("depth", d(np.zeros((40, 66, 3), np.uint8)).shape)
for call in (lambda: DinoFeatures("ompp-test/absent"), lambda: DinoFeatures(None)):
    try:
        call()
    except OmppInputError as e:
        print("error:", e)
"""


def hub_snapshot(cache, model_id, save):
    """The Hugging Face cache's layout for ``model_id``: refs/main naming a snapshot that
    holds what ``save(folder)`` writes (as ``huggingface-cli download`` leaves it)."""
    commit = "0123456789abcdef0123456789abcdef01234567"
    repo = cache / ("models--" + model_id.replace("/", "--"))
    save(repo / "snapshots" / commit)
    (repo / "refs").mkdir(parents=True)
    (repo / "refs" / "main").write_text(commit)


def test_model_ids_load_from_the_hugging_face_cache_offline_and_say_what_is_missing(tmp_path):
    """In a fresh process (the hub's settings are read at import), with HF_HOME at a cache
    holding two tiny models under model ids and the hub switched off."""
    import os
    import subprocess
    import sys
    cache = tmp_path / "hf" / "hub"
    hub_snapshot(cache, "ompp-test/tiny-dinov2", save_dinov2)
    hub_snapshot(cache, "ompp-test/tiny-zoedepth", lambda f: save_depth_model("zoedepth", f))
    env = dict(os.environ, HF_HOME=str(tmp_path / "hf"), HF_HUB_OFFLINE="1")
    env.pop("HF_HUB_CACHE", None)
    r = subprocess.run([sys.executable, "-c", HUB_CACHE_CHECK], env=env, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    lines = r.stdout.splitlines()
    assert "dino (2, 3, 32)" in lines and "depth (40, 66)" in lines, r.stdout
    errors = [ln for ln in lines if ln.startswith("error:")]
    assert len(errors) == 2, r.stdout
    assert "model ompp-test/absent is not in" in errors[0] and str(cache) in errors[0]
    assert "HF_HUB_OFFLINE" in errors[0] and "--matches sift works without weights" in errors[0]
    # no weights given: the release's DINOv2 by its model id, from the same cache
    assert "model facebook/dinov2-small is not in" in errors[1]
