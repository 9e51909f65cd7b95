"""A randomly initialised package with the **shipped model's shapes** (ModelConfig defaults:
T = 120, width 256, 4 layers, PC 128; Xsens 23 skeleton), for timing the engine before a trained
package exists. Not a model: its outputs are noise-shaped.

    python -m hmd2_training.bench_package --out /tmp/bench-package [--window 120] [--steps 5]
"""
import argparse
import json
import pathlib
import tempfile

import numpy as np
import torch

from .config import DiffusionConfig, ModelConfig, TrainConfig
from .export import export
from .model import Denoiser, PCAutoencoder
from .tiny import GOLDEN


def make(out, window=120, steps=5, seed=0):
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    k = json.loads(GOLDEN.read_text())["skeleton"]
    skel = {"name": k["name"], "names": k["names"], "parents": k["parents"], "mean_offsets": k["offsets"],
            "head_frame_xyzw": [0.0, 0.0, 0.0, 1.0]}
    mc = ModelConfig(n_joints=len(k["names"]), window=window, dropout=0.0)
    cfg = TrainConfig(kind="diffusion", model=mc, diffusion=DiffusionConfig(sample_steps=steps))
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        run, ae_run = tmp / "run", tmp / "ae"
        run.mkdir(), ae_run.mkdir()
        m = Denoiser(mc)
        for p in m.parameters():
            if p.dim() > 1 and not p.abs().sum():
                torch.nn.init.normal_(p, std=0.02)
        torch.save(m.state_dict(), run / "model.pt")
        torch.save(PCAutoencoder(mc.pc_dim).state_dict(), ae_run / "model.pt")
        stats = {"head_mean": rng.normal(0, 0.1, 18), "head_std": rng.uniform(0.5, 2.0, 18),
                 "pc_mean": rng.normal(0, 0.1, mc.pc_dim), "pc_std": rng.uniform(0.5, 2.0, mc.pc_dim)}
        (run / "config.json").write_text(json.dumps(cfg.to_dict()))
        np.savez(run / "stats.npz", **{a: b.astype(np.float32) for a, b in stats.items()})
        sk = tmp / "skeleton.json"
        sk.write_text(json.dumps(skel))
        return export(run, out, ae_run, sk, name="random-shipped-shapes", seed=seed)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True)
    p.add_argument("--window", type=int, default=120)
    p.add_argument("--steps", type=int, default=5)
    a = p.parse_args()
    m = make(a.out, a.window, a.steps)
    print(json.dumps({"out": a.out, "int8": m.get("int8")}))


if __name__ == "__main__":
    main()
