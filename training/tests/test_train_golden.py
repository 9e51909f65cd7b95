"""A few training steps of every model kind from a fixed seed give the losses and weights the
trainer gave before devices, shards and DDP were added (tests/data/golden_train.json, recorded
with the code of commit 6a87f6d on this 2-core CPU). Any change in what a step computes or in
the order random numbers are drawn moves the losses by ~1e-2; CPU float differences stay ~1e-6."""
import json
import pathlib

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from conftest import write_tensors
from hmd2_training.config import ModelConfig, TrainConfig
from hmd2_training.train import train

GOLDEN = pathlib.Path(__file__).parent / "data" / "golden_train.json"


def golden_cfg(kind, data, out, **kw):
    c = TrainConfig(data=str(data), out=str(out), kind=kind, batch=8, max_steps=4, log_every=1, val_every=2,
                    ckpt_every=100, position_loss=0.5, t_focus=0.5, ema=0.9, mirror=0.5, pc_noise=0.5,
                    velocity_loss=1.0, seed=3,
                    model=ModelConfig(width=32, layers=1, heads=2, encoder_hidden=32, pc_dim=16, dropout=0.1))
    for k, v in kw.items():
        setattr(c, k, v)
    return c


def fingerprint(sd):
    """Σ over tensors of <w, r>, r a fixed pseudo-random vector per tensor: moves with any weight."""
    tot = 0.0
    for i, (_, v) in enumerate(sorted(sd.items())):
        r = np.random.default_rng(i).standard_normal(v.numel())
        tot += float(np.dot(v.double().reshape(-1).numpy(), r))
    return tot


def summary(run):
    log = [json.loads(l) for l in (run / "log.jsonl").read_text().splitlines()]
    sd = torch.load(run / "model.pt")
    return {"loss": [r["loss"] for r in log], "val_loss": [r.get("val_loss") for r in log],
            "weight_sum": float(sum(v.double().sum() for v in sd.values())),
            "weight_abs": float(sum(v.double().abs().sum() for v in sd.values())),
            "fingerprint": fingerprint(sd)}


def run_all(tmp, **extra):
    """Every kind as the golden recorded it; ``extra``: more TrainConfig fields (e.g. device)."""
    data, more = write_tensors(tmp / "t", seed=0), write_tensors(tmp / "x", seed=1)
    out = {}
    train(golden_cfg("pc_autoencoder", data, tmp / "ae", batch=16, lr=1e-3, **extra))
    out["pc_autoencoder"] = summary(tmp / "ae")
    for kind in ["diffusion", "diffusion_nopc", "regressor", "motion_autoencoder"]:
        c = golden_cfg(kind, data, tmp / kind, **extra)
        if kind in ("diffusion", "regressor"):
            c.extra_data, c.extra_fraction = [str(more)], 0.5
        if kind == "diffusion_nopc":
            c.l1_loss = 1
        train(c, pc_ae_dir=tmp / "ae" if kind == "diffusion" else None)
        out[kind] = summary(tmp / kind)
    return out


def assert_matches_golden(got):
    want = json.loads(GOLDEN.read_text())
    for kind, w in want.items():
        g = got[kind]
        np.testing.assert_allclose(g["loss"], w["loss"], rtol=1e-4, err_msg=kind)
        np.testing.assert_allclose([v for v in g["val_loss"] if v is not None],
                                   [v for v in w["val_loss"] if v is not None], rtol=1e-4, err_msg=kind)
        np.testing.assert_allclose(g["weight_abs"], w["weight_abs"], rtol=1e-5, err_msg=kind)
        np.testing.assert_allclose(g["fingerprint"], w["fingerprint"], rtol=1e-4, atol=1e-3, err_msg=kind)


def test_cpu_steps_match_the_recorded_golden(tmp_path):
    torch.set_num_threads(1)
    assert_matches_golden(run_all(tmp_path))
