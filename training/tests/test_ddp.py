"""Data-parallel training under torchrun: 2 gloo ranks on the CPU against 1 process on the same
global batch, through the command line, for the PC autoencoder and the full diffusion model
(PC features encoded by rank 0, mirror, position loss, t-focus, a second tensor folder in every
batch, padded windows) — 3 steps, then resumed to 5 under DDP.

Tolerance: losses within 1e-5 (relative) of the one-process run, 99.9 % of the weights within
1e-5 (absolute) and all within 5 steps × lr (Adam's bound: a weight whose gradient is ~0 moves by
up to lr per step, in a direction a float-order difference can flip). The ranks compute the same
global batch, random draws and loss normalisation, so only the order of float sums differs
(measured: after 3 steps, every weight within 6e-7). Dropout is 0: each rank draws its own
dropout masks, so with dropout the runs agree in distribution only."""
import contextlib
import io
import json
import os
import shutil
import subprocess
import sys
from unittest import mock

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from conftest import ROOT, write_tensors
from hmd2_training.train import main as train_main

COMMON = ["--batch", "8", "--log-every", "1", "--val-every", "2", "--ckpt-every", "100", "--seed", "5",
          "--width", "32", "--layers", "1", "--heads", "2", "--dropout", "0", "--threads", "1", "--device", "cpu"]


def run(args, nproc, steps):
    """The training command line: in this process (1), or under torchrun (2 ranks)."""
    args = args + COMMON + ["--max-steps", str(steps)]
    if nproc == 1:
        with mock.patch.object(sys, "argv", ["train"] + args), contextlib.redirect_stdout(io.StringIO()):
            train_main()
        return
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(ROOT / "training"))
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", str(nproc),
           "-m", "hmd2_training.train"]
    r = subprocess.run(cmd + args, cwd=ROOT / "training", env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]


def log(run_dir):
    return [json.loads(l) for l in (run_dir / "log.jsonl").read_text().splitlines()]


def test_two_gloo_ranks_match_one_process(tmp_path):
    data, more = write_tensors(tmp_path / "t", seed=0), write_tensors(tmp_path / "x", seed=1)
    runs = {}
    for nproc in (1, 2):
        # Each run its own copy of the data: the PC features are written next to the tensors.
        d = tmp_path / f"n{nproc}"
        shutil.copytree(data, d / "t"), shutil.copytree(more, d / "x")
        ae, full = d / "ae", d / "full"
        run(["--kind", "pc_autoencoder", "--data", str(d / "t"), "--out", str(ae), "--batch", "8"], nproc, 3)
        args = ["--kind", "diffusion", "--data", str(d / "t"), "--out", str(full), "--pc-ae", str(ae),
                "--extra-data", str(d / "x"), "--extra-fraction", "0.5", "--mirror", "0.5", "--position-loss", "0.5",
                "--t-focus", "0.5", "--ema", "0.9"]
        run(args, nproc, 3)
        run(args, nproc, 5)   # resumed from ckpt.pt
        runs[nproc] = d
    for name in ("ae", "full"):
        one, two = log(runs[1] / name), log(runs[2] / name)
        assert [r["step"] for r in one] == [r["step"] for r in two]
        np.testing.assert_allclose([r["loss"] for r in two], [r["loss"] for r in one], rtol=1e-5, err_msg=name)
        v1 = [r["val_loss"] for r in one if "val_loss" in r]
        np.testing.assert_allclose([r["val_loss"] for r in two if "val_loss" in r], v1, rtol=1e-5, err_msg=name)
        a = torch.load(runs[1] / name / "model.pt")
        b = torch.load(runs[2] / name / "model.pt")
        assert a.keys() == b.keys()
        d = np.concatenate([(a[k] - b[k]).abs().reshape(-1).numpy() for k in a])
        # Adam moves a weight whose gradient is ~0 by up to lr per step whatever the gradient's
        # size, so a float-order difference can flip a handful of them: bounded by steps · lr.
        assert np.percentile(d, 99.9) < 1e-5 and d.max() < 5 * 2e-4, (name, np.percentile(d, 99.9), d.max())
    assert [r["step"] for r in log(runs[2] / "full")] == [1, 2, 3, 4, 5]
    phases = [json.loads(l) for l in (runs[2] / "full" / "phases.jsonl").read_text().splitlines()]
    assert [(p["from_step"], p["to_step"], p["world_size"]) for p in phases] == [(0, 3, 2), (3, 5, 2)]
    # The runs really trained (two runs that trained nothing would also agree).
    losses = [r["loss"] for r in log(runs[2] / "full")]
    assert len(set(losses)) == 5
