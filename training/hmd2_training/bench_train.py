"""Training throughput: steps/s (and windows/s) of the shipped runs' model and batch, measured
from the training log after a warm-up, so setup (PC-feature encoding, statistics) is excluded,
and the process CPU seconds per step (robust to other processes on a shared machine).

    python -m hmd2_training.bench_train --data ../data/bench-120/tensors --steps 50 --warmup 10 [--device cuda --batch 256]

Each kind trains in a fresh temporary folder with the shipped recipe's settings (width 128,
4 layers, 4 heads, batch 32, mirror 0.5, EMA 0.999; the full model with the PC condition reads a
PC autoencoder trained here for 20 steps). Prints one JSON line per kind.
"""
import argparse
import dataclasses
import json
import os
import pathlib
import tempfile
import time

import torch

from .config import ModelConfig, TrainConfig
from .train import train

KINDS = {
    "diffusion": dict(l1_loss=1, position_loss=0.0, mirror=0.5, ema=0.999, lr=5e-5),
    "diffusion_nopc": dict(position_loss=0.5, mirror=0.5, ema=0.999, lr=5e-5),
    "regressor": dict(mirror=0.5, ema=0.999, lr=2e-4),
}


def bench(data, kind, steps, warmup, tmp, threads=1, batch=32, width=128, layers=4, heads=4, **extra):
    fields = {f.name for f in dataclasses.fields(TrainConfig)}
    kw = {k: v for k, v in {**KINDS[kind], **extra}.items() if k in fields}
    cfg = TrainConfig(data=str(data), out=str(tmp / f"{kind}-{batch}"), kind=kind, batch=batch, max_steps=steps,
                      max_minutes=600, log_every=1, val_every=10 ** 9, ckpt_every=10 ** 9, threads=threads,
                      model=ModelConfig(width=width, layers=layers, heads=heads), **kw)
    ae = None
    if kind == "diffusion":
        ae = tmp / "pc_ae"
        if not (ae / "model.pt").exists():
            train(TrainConfig(data=str(data), out=str(ae), kind="pc_autoencoder", batch=128, max_steps=20,
                              log_every=10 ** 9, val_every=10 ** 9, ckpt_every=10 ** 9, lr=1e-3, threads=threads))
    # The warm-up steps, then (resumed from ckpt.pt) the measured ones: the process CPU time of the
    # second call is the steps' cost (plus a resume's setup, small here), less sensitive to other
    # processes on a shared machine than the wall time, which the log also gives.
    train(dataclasses.replace(cfg, max_steps=warmup), pc_ae_dir=ae)
    c0 = time.process_time()
    train(cfg, pc_ae_dir=ae)
    cpu = time.process_time() - c0
    out = pathlib.Path(cfg.out)
    log = {r["step"]: r for r in map(json.loads, (out / "log.jsonl").read_text().splitlines())}
    seconds = (log[steps]["minutes"] - log[warmup + 1]["minutes"]) * 60
    n = steps - warmup - 1
    phases = out / "phases.jsonl"
    device = json.loads(phases.read_text().splitlines()[-1]).get("device", "cpu") if phases.exists() else "cpu"
    return {"kind": kind, "batch": batch, "width": width, "layers": layers, "steps": n,
            "seconds": round(seconds, 2), "steps_per_s": round(n / seconds, 3),
            "windows_per_s": round(batch * n / seconds, 1),
            "cpu_s_per_step": round(cpu / (steps - warmup), 4), "threads": threads, "device": device,
            "load": os.getloadavg()[0], "torch": torch.__version__}


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", required=True, help="a tensors folder (hmd2 dataset … --out D: D/tensors)")
    p.add_argument("--steps", type=int, default=120)
    p.add_argument("--warmup", type=int, default=20)
    p.add_argument("--kind", nargs="+", default=list(KINDS))
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--device", help="cpu | cuda | auto (trainers that have the option)")
    p.add_argument("--batch", type=int, default=32)
    p.add_argument("--width", type=int, default=128)
    p.add_argument("--layers", type=int, default=4)
    p.add_argument("--heads", type=int, default=4)
    a = p.parse_args()
    extra = {"device": a.device} if a.device else {}
    with tempfile.TemporaryDirectory() as tmp:
        for kind in a.kind:
            r = bench(a.data, kind, a.steps, a.warmup, pathlib.Path(tmp), a.threads, a.batch, a.width, a.layers,
                      a.heads, **extra)
            print("BENCH " + json.dumps(r), flush=True)


if __name__ == "__main__":
    main()
