"""An exported package runs in ONNX Runtime exactly as in PyTorch (golden pairs), for any batch."""
import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")
ort = pytest.importorskip("onnxruntime")

from hmd2_training import diffusion as D
from hmd2_training.tiny import make


@pytest.fixture(scope="module", params=["diffusion", "regressor", "motion_autoencoder"])
def package(tmp_path_factory, request):
    out = tmp_path_factory.mktemp(request.param)
    make(out, request.param, window=16)
    return out, json.loads((out / "manifest.json").read_text())


def session(pkg, graph):
    out, m = pkg
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    return ort.InferenceSession(str(out / m["graphs"][graph]["file"]), so)


def golden(pkg, name):
    out, m = pkg
    return np.load(out / m["golden"]["files"][name])


def test_manifest_is_complete(package):
    _, m = package
    assert m["format"] == "hmd2-model-package" and m["fps"] == 60 and m["window"] == 16
    assert len(m["skeleton"]["names"]) * 6 == m["motion_dim"]
    if m["kind"] == "diffusion":
        a = np.array(m["schedule"]["alphas_cumprod"])
        assert len(a) == m["schedule"]["train_steps"] and np.all(np.diff(a) < 0)


def test_graph_matches_pytorch_golden_for_batches(package):
    out, m = package
    tol = m["golden"]["tolerance"]
    if m["kind"] == "motion_encoder":
        s = session(package, "motion_encoder")
        y = s.run(None, {"motion": golden(package, "motion")})[0]
        np.testing.assert_allclose(y, golden(package, "motion_feature"), atol=tol)
        return
    if m["kind"] == "regressor":
        s = session(package, "regressor")
        y = s.run(None, {"head": golden(package, "head")})[0]
        np.testing.assert_allclose(y, golden(package, "regressor_motion"), atol=tol)
        return
    s = session(package, "denoiser")
    names = [i["name"] for i in m["graphs"]["denoiser"]["inputs"]]
    feeds = {n: golden(package, n) for n in names}
    np.testing.assert_allclose(s.run(None, feeds)[0], golden(package, "x0"), atol=tol)
    # Batch of 3 identical rows gives the same row three times.
    feeds3 = {n: np.concatenate([v] * 3) for n, v in feeds.items()}
    y3 = s.run(None, feeds3)[0]
    for b in range(3):
        np.testing.assert_allclose(y3[b:b + 1], golden(package, "x0"), atol=tol)
    pc = session(package, "pc_encoder")
    np.testing.assert_allclose(pc.run(None, {"voxels": golden(package, "voxels")})[0],
                               golden(package, "pc_feature_of_voxels"), atol=tol)


def test_ddim_golden_run_is_reproduced_with_onnx(package):
    out, m = package
    if m["kind"] != "diffusion":
        pytest.skip("regressor has no sampler")
    s = session(package, "denoiser")
    feeds = {n: golden(package, n) for n in ["head", "pc", "pc_keep"]}
    alphas = np.array(m["schedule"]["alphas_cumprod"])

    def denoise(x, t):
        return torch.from_numpy(s.run(None, {"x_t": x.numpy(), "t": np.array([t], np.float32), **feeds})[0])

    x = D.ddim_sample(denoise, None, alphas, m["golden"]["ddim"]["steps"], eta=0.0,
                      init_noise=torch.from_numpy(golden(package, "ddim_init_noise")))
    np.testing.assert_allclose(x.numpy(), golden(package, "ddim_sample"), atol=m["golden"]["tolerance"])
