import os
import tempfile

import numpy as np
import pytest
import torch

from data_prep.prepare import prepare_scene
from data_prep.synthetic import SyntheticSpec, make_video
from ompp.config import tiny, with_fields

# one thread: with two, torch slowed ten-fold whenever the other core was busy
torch.set_num_threads(1)
# numba's compiled kernels are cached in a temporary folder, not beside the package
os.environ.setdefault("NUMBA_CACHE_DIR", os.path.join(tempfile.gettempdir(), "ompp-numba"))
# and hypothesis keeps its caches there too, not in the checkout (tests write only there)
os.environ.setdefault("HYPOTHESIS_STORAGE_DIRECTORY",
                      os.path.join(tempfile.gettempdir(), "ompp-hypothesis"))


@pytest.fixture(scope="session")
def small_video():
    return make_video(SyntheticSpec(width=96, height=72, n_frames=12, n_tracks=80, seed=3))


@pytest.fixture(scope="session")
def small_cfg():
    cfg = tiny()
    return with_fields(cfg, {"prep.video.max_side": None, "prep.matches.min_gap": 5})


@pytest.fixture(scope="session")
def small_scene(small_video, small_cfg, tmp_path_factory):
    root = tmp_path_factory.mktemp("scene")
    return prepare_scene(small_video.frames, root, small_cfg.prep, log=lambda m: None)


@pytest.fixture
def rng():
    return np.random.default_rng(0)
