"""Moves a trained denoiser between the full model and the paper's no-PC ablation, exactly.

``drop_pc`` starts the ablation from a trained full model, so that the ablation gets the same
training history instead of a fresh, shorter one.

The full denoiser replaces a dropped PC by a learned null feature (model.py), so removing the PC
columns from the first token-encoder layer and adding ``W_pc · null_pc`` to its bias gives a
no-PC denoiser that computes exactly the full model with the PC dropped (classifier-free guidance
w = 0). ``train --kind diffusion_nopc`` then resumes from the written ``ckpt.pt`` (fresh Adam
moments, the step count and elapsed minutes of the source, so lr schedules line up).

    python -m hmd2_training.ablate --run ../checkpoints/hmd2 --out ../checkpoints/hmd2_nopc

``add_pc`` goes the other way (``--add-pc``): a trained no-PC denoiser becomes a full one whose PC
columns and null feature are zero, so at the start it computes exactly the ablation whatever the
PC, and ``train --kind diffusion`` then learns the PC's contribution on top of a body model that
never saw a training scene (session 10: docs/results/pc-late/).

    python -m hmd2_training.ablate --add-pc --run ../checkpoints/hmd2_nopc --out ../checkpoints/hmd2_pc_late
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


def add_pc(state: dict, cfg: ModelConfig, pc_dim: int) -> dict:
    """The state dict of a no-PC denoiser (``cfg.pc_dim`` = 0) → that of the same denoiser with a
    ``pc_dim`` PC input whose weights and null feature are zero: equal to the no-PC one for any PC."""
    w = state["encoder.0.weight"]
    at = cfg.motion_dim + cfg.head_dim
    if cfg.pc_dim != 0 or w.shape[1] != at + cfg.image_dim:
        raise ValueError(f"encoder.0.weight has {w.shape[1]} inputs and pc_dim is {cfg.pc_dim}; "
                         f"a no-PC denoiser has {at}+{cfg.image_dim} and pc_dim 0")
    out = dict(state)
    out["encoder.0.weight"] = torch.cat([w[:, :at], w.new_zeros(w.shape[0], pc_dim), w[:, at:]], dim=1)
    out["null_pc"] = w.new_zeros(pc_dim)
    return out


def _convert(run, out, pc_dim: int, convert, what: str) -> pathlib.Path:
    """Writes ``out/ckpt.pt``: the run's weights and EMA through ``convert(state, source_cfg)``
    into a denoiser with ``pc_dim``, fresh Adam moments, the source's step and elapsed time."""
    run, out = pathlib.Path(run), pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cfg = json.loads((run / "config.json").read_text())
    model_cfg = ModelConfig(**cfg["model"])
    st = torch.load(run / "ckpt.pt", weights_only=False)
    model = Denoiser(ModelConfig(**{**cfg["model"], "pc_dim": pc_dim}))
    model.load_state_dict(convert(st["model"], model_cfg))
    opt = torch.optim.AdamW(model.parameters(), lr=cfg["lr"], weight_decay=cfg["weight_decay"])
    state = {"model": model.state_dict(), "step": st["step"], "elapsed": st["elapsed"], "opt": opt.state_dict()}
    if "ema" in st:
        state["ema"] = convert(st["ema"], model_cfg)
    torch.save(state, out / "ckpt.pt")
    print(f"wrote {out / 'ckpt.pt'} (step {st['step']}, {st['elapsed'] / 60:.0f} min, {what}) from {run}")
    return out / "ckpt.pt"


def ablate(run, out) -> pathlib.Path:
    """``out/ckpt.pt``: the no-PC denoiser of the full model in ``run`` (PC input folded away)."""
    return _convert(run, out, 0, drop_pc, "PC dropped")


def restore_pc(run, out, pc_dim: int = 128) -> pathlib.Path:
    """``out/ckpt.pt``: the full denoiser (zero PC weights) of the no-PC model in ``run``."""
    return _convert(run, out, pc_dim, lambda st, c: add_pc(st, c, pc_dim), "PC added")


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--run", required=True, help="the source run folder (ckpt.pt, config.json)")
    p.add_argument("--out", required=True)
    p.add_argument("--add-pc", action="store_true", help="no-PC → full model (zero PC weights) instead of full → no-PC")
    a = p.parse_args()
    restore_pc(a.run, a.out) if a.add_pc else ablate(a.run, a.out)


if __name__ == "__main__":
    main()
