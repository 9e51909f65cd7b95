"""Training smoke test: `hmd2 dataset` on a few real clips → a few training steps of every model
kind → ONNX export → the Rust engine loads the package and runs `hmd2 infer`. Minutes, not hours."""
import json
import os
import pathlib
import subprocess

import numpy as np
import pytest

torch = pytest.importorskip("torch")
ort = pytest.importorskip("onnxruntime")

from hmd2_training.config import ModelConfig, TrainConfig
from hmd2_training.export import export
from hmd2_training.train import train

ROOT = pathlib.Path(__file__).resolve().parents[2]
BANDAI = ROOT.parent / "shared" / "data" / "bandai-namco"


def hmd2_binary():
    exe = ROOT / "target" / "debug" / "hmd2"
    if not exe.exists():
        subprocess.run(["cargo", "build", "-q", "-p", "hmd2-cli"], cwd=ROOT, check=True)
    return exe


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    if not BANDAI.is_dir():
        pytest.skip("../shared/data/bandai-namco not found")
    out = tmp_path_factory.mktemp("ds")
    subprocess.run([str(hmd2_binary()), "dataset", "--bvh", str(BANDAI), "--out", str(out), "--limit", "24",
                    "--window", "32", "--stride", "16"], check=True, capture_output=True)
    return out


def small(kind, data, out):
    return TrainConfig(data=str(data / "tensors"), out=str(out), kind=kind, batch=4, max_steps=3, log_every=1,
                       val_every=1, ckpt_every=2, position_loss=0.5, t_focus=0.5, ema=0.9, model=ModelConfig(width=32, layers=1, heads=2, encoder_hidden=32,
                                                                     pc_dim=16, dropout=0.0))


def test_train_export_and_run_in_the_engine(dataset, tmp_path):
    torch.set_num_threads(1)
    ae = tmp_path / "pc_ae"
    train(small("pc_autoencoder", dataset, ae))
    for kind in ["diffusion", "diffusion_nopc", "regressor", "motion_autoencoder"]:
        run = tmp_path / kind
        train(small(kind, dataset, run), pc_ae_dir=ae if kind == "diffusion" else None)
        log = [json.loads(l) for l in (run / "log.jsonl").read_text().splitlines()]
        assert log[-1]["step"] == 3 and np.isfinite(log[-1]["loss"])
        pkg = tmp_path / f"pkg_{kind}"
        m = export(run, pkg, ae if kind == "diffusion" else None, dataset / "tensors" / "train" / "skeleton.json")
        for g in m["graphs"].values():
            ort.InferenceSession(str(pkg / g["file"]))
        if kind == "motion_autoencoder":
            continue
        seq = sorted((dataset / "sequences").iterdir())[0]
        env = dict(os.environ, ORT_DYLIB_PATH=str(next(pathlib.Path(ort.__file__).parent.glob("capi/libonnxruntime.so.*"))))
        r = subprocess.run([str(hmd2_binary()), "infer", "--sequence", str(seq), "--model", str(pkg), "--steps", "2",
                            "--latency", "8", "--out", str(tmp_path / f"{kind}.glb")], env=env, capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        assert (tmp_path / f"{kind}.glb").stat().st_size > 1000

    # Resuming continues from the checkpoint instead of starting over.
    cfg = small("regressor", dataset, tmp_path / "regressor")
    cfg.max_steps = 5
    train(cfg)
    log = [json.loads(l) for l in (tmp_path / "regressor" / "log.jsonl").read_text().splitlines()]
    assert log[-1]["step"] == 5 and sum(1 for r in log if r["step"] == 1) == 1
