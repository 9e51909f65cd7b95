"""A tiny randomly initialised model package, for developing and testing the engine before (and
independently of) a trained one. Not a model: its outputs are noise-shaped.

    python -m hmd2_training.tiny --out crates/hmd2-infer/tests/data/tiny-diffusion

Skeleton: hmd2-core's Xsens 23 (from tests/golden/kinematics.json). Normalisation statistics are
drawn at random (so that the baked-in normalisation is exercised by the golden pairs).
"""
import argparse
import json
import pathlib
import tempfile

import numpy as np
import torch

from .config import DiffusionConfig, ModelConfig, TrainConfig
from .export import export
from .model import Denoiser, HeadOnlyRegressor, MotionAutoencoder, PCAutoencoder

GOLDEN = pathlib.Path(__file__).resolve().parents[2] / "tests" / "golden" / "kinematics.json"


def make(out, kind="diffusion", window=32, seed=0, skeleton=None):
    """``skeleton``: a skeleton.json of exported tensors (default: hmd2-core's Xsens 23)."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    if skeleton:
        skel = json.loads(pathlib.Path(skeleton).read_text())
    else:
        k = json.loads(GOLDEN.read_text())["skeleton"]
        skel = {"name": k["name"], "names": k["names"], "parents": k["parents"], "mean_offsets": k["offsets"],
                "head_frame_xyzw": [0.0, 0.0, 0.0, 1.0]}
    mc = ModelConfig(n_joints=len(skel["names"]), window=window, width=32, layers=2, heads=2, encoder_hidden=64,
                     dropout=0.0, pc_dim=0 if kind != "diffusion" else 16)
    cfg = TrainConfig(kind=kind, model=mc, diffusion=DiffusionConfig(train_steps=100, sample_steps=4))
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        run, ae_run = tmp / "run", tmp / "ae"
        run.mkdir(), ae_run.mkdir()
        stats = {"head_mean": rng.normal(0, 0.1, 18), "head_std": rng.uniform(0.5, 2.0, 18)}
        if kind == "regressor":
            m = HeadOnlyRegressor(mc)
        elif kind == "motion_autoencoder":
            m = MotionAutoencoder(mc.motion_dim, mc.window)
        else:
            m = Denoiser(mc)
            # adaLN-Zero starts as the identity; perturb so time and conditions matter in the golden pairs.
            for p in m.parameters():
                if p.dim() > 1 and not p.abs().sum():
                    torch.nn.init.normal_(p, std=0.05)
        if mc.pc_dim:
            ae = PCAutoencoder(mc.pc_dim)
            torch.save(ae.state_dict(), ae_run / "model.pt")
            stats["pc_mean"], stats["pc_std"] = rng.normal(0, 0.1, mc.pc_dim), rng.uniform(0.5, 2.0, mc.pc_dim)
        torch.save(m.state_dict(), run / "model.pt")
        (run / "config.json").write_text(json.dumps(cfg.to_dict()))
        np.savez(run / "stats.npz", **{a: b.astype(np.float32) for a, b in stats.items()})
        sk = tmp / "skeleton.json"
        sk.write_text(json.dumps(skel))
        return export(run, out, ae_run if mc.pc_dim else None, sk, name=f"tiny-random-{kind}", seed=seed)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True)
    p.add_argument("--kind", default="diffusion", choices=["diffusion", "diffusion_nopc", "regressor", "motion_autoencoder"])
    p.add_argument("--window", type=int, default=32)
    p.add_argument("--skeleton", help="skeleton.json of exported tensors (default: Xsens 23)")
    a = p.parse_args()
    make(a.out, a.kind, a.window, skeleton=a.skeleton)


if __name__ == "__main__":
    main()
