"""PyTorch eager timings of a model package's denoiser, for the engine's ``hmd2 bench``.

    python -m hmd2_training.bench_torch --package models/hmd2-bandai --steps 5 --batch 1 [--threads 1]

Rebuilds the denoiser (and PC encoder) from the package's ``torch_*.pt`` weights and
``manifest.training.config.model`` (export.py writes both), runs on the CPU with the given thread
count (default 1, like the engine's sessions), and prints one JSON object: median and p99 of one
denoiser call, of one window of S DDIM steps (``diffusion.ddim_sample``, the same loop as the
training code), and of one PC-encoder call over T frames. Inputs are random with the package's
shapes; the values do not affect the timing.
"""
import argparse
import json
import pathlib
import time

import numpy as np
import torch

from . import diffusion as D
from .config import ModelConfig
from .export import DenoiserGraph
from .model import Denoiser, PCAutoencoder, PCEncoder


def timed(fn, repeats, warmup=3):
    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append((time.perf_counter() - t0) * 1e3)
    return {"median_ms": float(np.median(ts)), "p99_ms": float(np.percentile(ts, 99)), "n": repeats}


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--package", required=True)
    p.add_argument("--steps", type=int)
    p.add_argument("--batch", type=int, default=1)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--repeats", type=int, default=30)
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    pkg = pathlib.Path(a.package)
    m = json.loads((pkg / "manifest.json").read_text())
    files = m.get("torch")
    if not files or "denoiser" not in files:
        raise SystemExit(f"{pkg}: the package has no torch weights (re-export it with hmd2_training.export)")
    mc = ModelConfig(**m["training"]["config"]["model"])
    stats = {k: np.asarray(v, dtype=np.float32) for k, v in m["normalization"].items() if k != "where"}
    graph = DenoiserGraph(Denoiser(mc), stats)
    graph.load_state_dict(torch.load(pkg / files["denoiser"]))
    graph.eval()
    B, T, F = a.batch, m["window"], m["motion_dim"]
    steps = a.steps or m["defaults"]["steps"]
    g = torch.Generator().manual_seed(0)
    x = torch.randn(B, T, F, generator=g)
    cond = [torch.randn(B, T, m["head_dim"], generator=g)]
    if mc.pc_dim:
        cond += [torch.randn(B, T, mc.pc_dim, generator=g), torch.ones(B)]
    tt = torch.full((B,), 500.0)
    alphas = np.asarray(m["schedule"]["alphas_cumprod"])
    out = {"torch_version": torch.__version__, "threads": a.threads, "batch": B, "window": T, "steps": steps}
    with torch.no_grad():
        out["denoiser"] = timed(lambda: graph(x, tt, *cond), a.repeats)
        out["window_ms"] = timed(lambda: D.ddim_sample(
            lambda xx, t: graph(xx, torch.full((B,), float(t)), *cond), (B, T, F), alphas, steps, eta=0.0,
            init_noise=x), max(5, a.repeats // 3))
        if mc.pc_dim and "pc_encoder" in files:
            enc = PCEncoder(PCAutoencoder(mc.pc_dim))
            enc.load_state_dict(torch.load(pkg / files["pc_encoder"]))
            enc.eval()
            vox = torch.rand(T, 10, 10, 10, generator=g) * 0.1
            out["pc_encoder_window"] = timed(lambda: enc(vox), a.repeats)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
