"""Starts the paper's no-PC ablation from a trained full model, so that the ablation gets the same
training history instead of a fresh, shorter one.

The full denoiser replaces a dropped PC by a learned null feature (model.py), so removing the PC
columns from the first token-encoder layer and adding ``W_pc · null_pc`` to its bias gives a
no-PC denoiser that computes exactly the full model with the PC dropped (classifier-free guidance
w = 0). ``train --kind diffusion_nopc`` then resumes from the written ``ckpt.pt`` (fresh Adam
moments, the step count and elapsed minutes of the source, so lr schedules line up).

    python -m hmd2_training.ablate --run ../checkpoints/hmd2 --out ../checkpoints/hmd2_nopc
"""
import argparse
import json
import pathlib

import torch

from .config import ModelConfig
from .model import Denoiser


def drop_pc(state: dict, cfg: ModelConfig) -> dict:
    """The state dict of a full denoiser (``cfg.pc_dim`` > 0) → that of the same denoiser
    without the PC input (pc_dim = 0), equal to the full one with the PC dropped."""
    pc_from = cfg.motion_dim + cfg.head_dim
    pc_to = pc_from + cfg.pc_dim
    w = state["encoder.0.weight"]
    if w.shape[1] != cfg.motion_dim + cfg.head_dim + cfg.pc_dim + cfg.image_dim:
        raise ValueError(f"encoder.0.weight has {w.shape[1]} inputs; the config says "
                         f"{cfg.motion_dim}+{cfg.head_dim}+{cfg.pc_dim}+{cfg.image_dim}")
    out = dict(state)
    out["encoder.0.weight"] = torch.cat([w[:, :pc_from], w[:, pc_to:]], dim=1).clone()
    out["encoder.0.bias"] = state["encoder.0.bias"] + w[:, pc_from:pc_to] @ state["null_pc"]
    out["null_pc"] = state["null_pc"][:0].clone()
    return out


def ablate(run, out) -> pathlib.Path:
    """Writes ``out/ckpt.pt``: the no-PC denoiser of the full model in ``run`` (weights and EMA
    with the PC input folded away, fresh Adam moments, the source's step and elapsed time)."""
    run, out = pathlib.Path(run), pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cfg = json.loads((run / "config.json").read_text())
    model_cfg = ModelConfig(**cfg["model"])
    st = torch.load(run / "ckpt.pt", weights_only=False)
    model = Denoiser(ModelConfig(**{**cfg["model"], "pc_dim": 0}))
    model.load_state_dict(drop_pc(st["model"], model_cfg))
    opt = torch.optim.AdamW(model.parameters(), lr=cfg["lr"], weight_decay=cfg["weight_decay"])
    state = {"model": model.state_dict(), "step": st["step"], "elapsed": st["elapsed"], "opt": opt.state_dict()}
    if "ema" in st:
        state["ema"] = drop_pc(st["ema"], model_cfg)
    torch.save(state, out / "ckpt.pt")
    print(f"wrote {out / 'ckpt.pt'} (step {st['step']}, {st['elapsed'] / 60:.0f} min) from {run}")
    return out / "ckpt.pt"


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--run", required=True, help="the full model's run folder (ckpt.pt, config.json)")
    p.add_argument("--out", required=True)
    a = p.parse_args()
    ablate(a.run, a.out)


if __name__ == "__main__":
    main()
