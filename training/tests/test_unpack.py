"""unpack recovers model.pt from a shipped package: it loads strictly, reproduces the package's
golden x0 through DenoiserGraph, and (where the run's own model.pt is still committed) equals it."""
import json
import pathlib

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from hmd2_training.export import DenoiserGraph
from hmd2_training.model import Denoiser
from hmd2_training.unpack import denoiser_state, model_config

ROOT = pathlib.Path(__file__).resolve().parents[2]
# The shipped diffusion packages and the runs they were exported from (checkpoints/README.md).
PACKAGES = {"hmd2": "v2/hmd2_l1", "hmd2-no-pc": "v2/hmd2_nopc_ctl"}


@pytest.mark.parametrize("name", sorted(PACKAGES))
def test_unpacked_weights_reproduce_the_golden_x0(name):
    pkg = ROOT / "models" / name
    manifest = json.loads((pkg / "manifest.json").read_text())
    state = denoiser_state(pkg)
    m = Denoiser(model_config(manifest))
    m.load_state_dict(state, strict=True)
    norm = manifest["normalization"]
    graph = DenoiserGraph(m, norm).eval()
    files = manifest["golden"]["files"]
    load = lambda k: torch.from_numpy(np.load(pkg / files[k]))
    args = [load("x_t"), load("t"), load("head")]
    if manifest["pc_dim"]:
        args += [load("pc"), load("pc_keep")]
    with torch.no_grad():
        x0 = graph(*args).numpy()
    np.testing.assert_allclose(x0, np.load(pkg / files["x0"]), atol=1e-5)


@pytest.mark.parametrize("name", sorted(PACKAGES))
def test_unpacked_weights_equal_the_runs_model_pt(name):
    run_model = ROOT / "checkpoints" / PACKAGES[name] / "model.pt"
    if not run_model.exists():
        pytest.skip(f"{run_model} is no longer committed (the package holds the weights)")
    state = denoiser_state(ROOT / "models" / name)
    saved = torch.load(run_model, map_location="cpu", weights_only=True)
    assert state.keys() == saved.keys()
    for k in saved:
        assert torch.equal(state[k], saved[k]), k
