"""Training loops for the PC autoencoder, the HMD² denoiser (with or without the PC condition)
and the head-only regressor. Resumes from ``<out>/ckpt.pt`` when it exists, so a long run can
span sessions.

    python -m hmd2_training.train --kind pc_autoencoder --data data/tensors --out runs/pc_ae
    python -m hmd2_training.train --kind diffusion --data data/tensors --out runs/hmd2 --pc-ae runs/pc_ae --position-loss 0.5 --mirror 0.5 --ema 0.999 --snapshot-every 250
    python -m hmd2_training.train --kind diffusion_nopc --data data/tensors --out runs/hmd2_nopc
    python -m hmd2_training.train --kind regressor --data data/tensors --out runs/regressor
    python -m hmd2_training.train --kind motion_autoencoder --data data/tensors --out runs/motion_ae

Then ``python -m hmd2_training.select`` picks the snapshot with the best validation MPJPE.
"""
import argparse
import copy
import dataclasses
import json
import pathlib
import time

import numpy as np
import torch
import torch.nn.functional as F

from . import diffusion as D
from .config import DiffusionConfig, ModelConfig, TrainConfig
from .data import Split, batch, normalization_stats
from .geometry import joint_positions_torch
from .mirror import Mirror
from .model import Denoiser, HeadOnlyRegressor, MotionAutoencoder, PCAutoencoder


def build_model(cfg: TrainConfig):
    if cfg.kind == "pc_autoencoder":
        return PCAutoencoder(cfg.model.pc_dim or 128)
    if cfg.kind == "regressor":
        return HeadOnlyRegressor(cfg.model)
    if cfg.kind == "motion_autoencoder":
        return MotionAutoencoder(cfg.model.motion_dim, cfg.model.window)
    return Denoiser(cfg.model)


def masked_mean(x, valid):
    """Mean of x [B, T, ...] over valid frames."""
    w = valid.view(*valid.shape, *([1] * (x.dim() - 2)))
    return (x * w).sum() / (w.sum() * x[0, 0].numel()).clamp(min=1)


def motion_loss(pred, target, valid, velocity_weight: float, l1: bool = False,
                position_weight: float = 0.0, skeleton=None, offsets=None):
    """Rotation loss (+ frame-to-frame rotation differences) on 6D, plus, with ``position_weight``,
    the mean Euclidean error of the FK joints relative to the head joint (m): the stitched body's
    MPJPE, since stitching puts the head where it was measured."""
    err = (pred - target).abs() if l1 else (pred - target) ** 2
    loss = masked_mean(err, valid)
    if velocity_weight:
        dv = (pred[:, 1:] - pred[:, :-1]) - (target[:, 1:] - target[:, :-1])
        dv = dv.abs() if l1 else dv ** 2
        loss = loss + velocity_weight * masked_mean(dv, valid[:, 1:] * valid[:, :-1])
    if position_weight:
        parents, head = skeleton["parents"], skeleton["groups"]["head"]
        p = joint_positions_torch(parents, offsets, pred)
        q = joint_positions_torch(parents, offsets, target)
        d = (p - p[:, :, head:head + 1]) - (q - q[:, :, head:head + 1])
        loss = loss + position_weight * masked_mean((d.square().sum(-1) + 1e-8).sqrt(), valid)
    return loss


@torch.no_grad()
def encode_pc_features(ae: PCAutoencoder, split: Split, chunk: int = 256, mirrored: bool = False):
    """Writes ``pc_features.npy`` [F, 128] float16 for every voxel row of the split (with
    ``mirrored``, ``pc_features_mirrored.npy``: the features of the left-right mirrored grids).
    Chunks of 256 grids keep the conv activations in cache: 3.1 s per 4,096 grids against 4.6 s
    in one chunk of 4,096 (one thread, AMD EPYC, session 10)."""
    ae.eval()
    F_ = split.voxels_u8.shape[0]
    path = split.dir / ("pc_features_mirrored.npy" if mirrored else "pc_features.npy")
    out = np.lib.format.open_memmap(path, mode="w+", dtype=np.float16, shape=(F_, ae.encoder[-3].out_channels))
    for s in range(0, F_, chunk):
        out[s:s + chunk] = ae.encode(split.voxels(np.arange(s, min(s + chunk, F_)), mirrored)).numpy().astype(np.float16)
    out.flush()
    setattr(split, "pc_features_mirrored" if mirrored else "pc_features", np.load(path, mmap_mode="r"))


def train(cfg: TrainConfig, pc_ae_dir=None):
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    out = pathlib.Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    train_split, val_split = Split(cfg.data, "train"), Split(cfg.data, "val")
    cfg.model.window = train_split.window
    cfg.model.n_joints = len(train_split.skeleton["names"])
    if cfg.kind in ("diffusion_nopc", "regressor", "motion_autoencoder"):
        cfg.model.pc_dim = 0
    need_pc = cfg.kind == "diffusion"
    if need_pc:
        ae = PCAutoencoder(cfg.model.pc_dim)
        ae.load_state_dict(torch.load(pathlib.Path(pc_ae_dir) / "model.pt"))
        for s in (train_split, val_split):
            if s.pc_features is None:
                encode_pc_features(ae, s)
        if cfg.mirror > 0 and train_split.pc_features_mirrored is None:
            encode_pc_features(ae, train_split, mirrored=True)
    extra_dirs = [cfg.extra_data] if isinstance(cfg.extra_data, str) else list(cfg.extra_data)
    extra_dirs = [d for d in extra_dirs if d] if cfg.extra_fraction > 0 else []
    extra_splits = [Split(d, "train") for d in extra_dirs]
    for d, s in zip(extra_dirs, extra_splits):
        if s.skeleton["names"] != train_split.skeleton["names"]:
            raise SystemExit(f"{d}: its skeleton differs from {cfg.data}'s")
        if need_pc and s.pc_features is None:
            encode_pc_features(ae, s)
        if need_pc and cfg.mirror > 0 and s.pc_features_mirrored is None:
            encode_pc_features(ae, s, mirrored=True)
    # Windows per batch from each split: the extra ones share round(extra_fraction · batch) evenly.
    n_extra = round(cfg.extra_fraction * cfg.batch) if extra_splits else 0
    per_split = [(train_split, cfg.batch - n_extra)] + [
        (s, n_extra // len(extra_splits) + (i < n_extra % len(extra_splits))) for i, s in enumerate(extra_splits)]
    # Left-right mirroring of a fraction cfg.mirror of the training windows (mirror.py).
    mirror = Mirror.from_split(train_split) if cfg.mirror > 0 else None
    model = build_model(cfg)
    # The exponential moving average of the weights (DiT/EDGE keep one): what model.pt and the
    # snapshots hold when cfg.ema > 0, because single checkpoints fluctuate.
    ema = copy.deepcopy(model).requires_grad_(False) if cfg.ema > 0 else None
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    step, elapsed = 0, 0.0
    ckpt = out / "ckpt.pt"
    if ckpt.exists():
        st = torch.load(ckpt, weights_only=False)
        model.load_state_dict(st["model"]), opt.load_state_dict(st["opt"])
        if ema is not None:
            ema.load_state_dict(st.get("ema", st["model"]))
        step, elapsed = st["step"], st["elapsed"]
        print(f"resumed at step {step}")
    stats = normalization_stats(train_split) if cfg.kind not in ("pc_autoencoder", "motion_autoencoder") else {}
    alphas = torch.tensor(D.cosine_alphas_cumprod(cfg.diffusion.train_steps, cfg.diffusion.cosine_s), dtype=torch.float32)
    rng = np.random.default_rng(cfg.seed + step)
    log = open(out / "log.jsonl", "a")
    t_start = time.time() - elapsed

    def loss_on(split, idx, train_mode: bool):
        if cfg.kind == "pc_autoencoder":
            rows = rng.integers(0, split.voxels_u8.shape[0], size=len(idx))
            v = split.voxels(np.sort(rows))
            # MSE of closeness (0.1 − d)/0.1, i.e. of distances in units of 0.1 m.
            return F.mse_loss(model.decode_closeness(model.encode(v)), model.closeness(v))
        flip = rng.random(len(idx)) < cfg.mirror if (train_mode and mirror is not None) else None
        b = batch(split, idx, stats, need_pc, mirror, flip)
        B, T = b["motion"].shape[:2]
        if cfg.kind == "motion_autoencoder":
            return motion_loss(model(b["motion"]), b["motion"], b["valid"], 0.0)
        if cfg.kind == "regressor":
            return motion_loss(model(b["head"]), b["motion"], b["valid"], cfg.velocity_loss, l1=True,
                               position_weight=cfg.position_loss, skeleton=split.skeleton, offsets=b["offsets"])
        t = rng.integers(0, cfg.diffusion.train_steps, size=B)
        focus = rng.random(B) < cfg.t_focus
        t[focus] = rng.integers(cfg.t_focus_from, cfg.diffusion.train_steps, size=int(focus.sum()))
        t = torch.from_numpy(t)
        noise = torch.randn_like(b["motion"])
        x_t = D.q_sample(b["motion"], t, alphas, noise)
        keep_pc = torch.from_numpy((rng.random(B) >= (cfg.cond_drop_pc if train_mode else 0)).astype(np.float32))
        pc = b.get("pc", torch.zeros(B, T, 0))
        if train_mode and cfg.pc_noise > 0:
            pc = pc + cfg.pc_noise * torch.randn_like(pc)
        x0 = model(x_t, t.float(), b["head"], pc, keep_pc, torch.zeros(B, T, 0), torch.zeros(B))
        return motion_loss(x0, b["motion"], b["valid"], cfg.velocity_loss, l1=bool(cfg.l1_loss),
                           position_weight=cfg.position_loss, skeleton=split.skeleton, offsets=b["offsets"])

    def lr_at(minutes: float) -> float:
        # Time-based, not step-based: on a shared CPU the steps a budget buys are unknown in advance.
        if cfg.decay_from_minutes < 0 or minutes <= cfg.decay_from_minutes:
            return cfg.lr
        frac = min(1.0, (minutes - cfg.decay_from_minutes) / max(1e-6, cfg.max_minutes - cfg.decay_from_minutes))
        return cfg.lr * (cfg.lr_final_frac + (1 - cfg.lr_final_frac) * 0.5 * (1 + np.cos(np.pi * frac)))

    while step < cfg.max_steps and (time.time() - t_start) < cfg.max_minutes * 60:
        model.train()
        for g in opt.param_groups:
            g["lr"] = lr_at((time.time() - t_start) / 60)
        loss = 0.0
        for split, n in per_split:
            if n > 0:
                loss = loss + loss_on(split, rng.choice(len(split), size=n, replace=False), True) * (n / cfg.batch)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        if ema is not None:
            ema_update(ema, model, cfg.ema)
        step += 1
        if step % cfg.log_every == 0 or step == 1:
            rec = {"step": step, "loss": float(loss.detach()), "minutes": (time.time() - t_start) / 60,
                   "lr": opt.param_groups[0]["lr"]}
            if step % cfg.val_every == 0 or step == 1:
                model.eval()
                with torch.no_grad():
                    vidx = np.random.default_rng(1).choice(len(val_split), size=min(2 * cfg.batch, len(val_split)), replace=False)
                    rec["val_loss"] = float(loss_on(val_split, vidx, False))
            print(json.dumps(rec), flush=True)
            log.write(json.dumps(rec) + "\n")
            log.flush()
        if step % cfg.ckpt_every == 0:
            save(model, opt, step, time.time() - t_start, cfg, stats, out, ema)
        if cfg.snapshot_every and step % cfg.snapshot_every == 0:
            # For model selection / weight averaging on the validation split (select.py).
            (out / "snapshots").mkdir(exist_ok=True)
            torch.save((ema if ema is not None else model).state_dict(), out / "snapshots" / f"{step}.pt")
    save(model, opt, step, time.time() - t_start, cfg, stats, out, ema)
    return model


@torch.no_grad()
def ema_update(ema, model, decay: float):
    """ema ← decay·ema + (1 − decay)·model, parameter by parameter; buffers are copied."""
    for e, p in zip(ema.parameters(), model.parameters()):
        e.lerp_(p, 1.0 - decay)
    for e, b in zip(ema.buffers(), model.buffers()):
        e.copy_(b)


def compact_optimizer_state(opt_state):
    """Adam's moments in bfloat16: halves the checkpoint (the committed ones stay under 20 MiB).
    ``Optimizer.load_state_dict`` casts them back to the parameters' float32 on resume."""
    state = {k: {n: v.to(torch.bfloat16) if torch.is_tensor(v) and v.is_floating_point() and v.dim() > 0 else v
                 for n, v in s.items()} for k, s in opt_state["state"].items()}
    return {**opt_state, "state": state}


def save(model, opt, step, elapsed, cfg, stats, out: pathlib.Path, ema=None):
    tmp = out / "ckpt.pt.tmp"
    state = {"model": model.state_dict(), "opt": compact_optimizer_state(opt.state_dict()), "step": step,
             "elapsed": elapsed}
    if ema is not None:
        state["ema"] = ema.state_dict()
    torch.save(state, tmp)
    tmp.replace(out / "ckpt.pt")
    torch.save((ema if ema is not None else model).state_dict(), out / "model.pt")
    (out / "config.json").write_text(json.dumps(cfg.to_dict(), indent=2))
    np.savez(out / "stats.npz", **stats)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--kind", required=True, choices=["pc_autoencoder", "motion_autoencoder", "diffusion", "diffusion_nopc", "regressor"])
    p.add_argument("--data", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--pc-ae", help="run folder of the PC autoencoder (for --kind diffusion)")
    p.add_argument("--extra-data", nargs="+", default=[],
                   help="more tensor folders of the same clips (other seeds' scenes, a stooped build) for --extra-fraction")
    for f in dataclasses.fields(TrainConfig):
        if f.type in (int, float, "int", "float") and f.name not in ("seed",):
            p.add_argument("--" + f.name.replace("_", "-"), type=type(f.default), default=f.default)
    p.add_argument("--seed", type=int, default=0)
    for f in dataclasses.fields(ModelConfig):
        if f.name in ("width", "layers", "heads"):
            p.add_argument("--" + f.name, type=int, default=f.default)
    p.add_argument("--sample-steps", type=int, default=DiffusionConfig.sample_steps)
    a = p.parse_args()
    model = ModelConfig(width=a.width, layers=a.layers, heads=a.heads)
    cfg = TrainConfig(data=a.data, out=a.out, kind=a.kind, model=model, extra_data=a.extra_data,
                      diffusion=DiffusionConfig(sample_steps=a.sample_steps),
                      **{f.name: getattr(a, f.name) for f in dataclasses.fields(TrainConfig)
                         if f.type in (int, float, "int", "float")})
    if a.kind == "pc_autoencoder" and a.lr == TrainConfig.lr:
        cfg.lr = 1e-3  # the paper's Adam lr for the autoencoder
    if a.kind == "diffusion" and not a.pc_ae:
        p.error("--kind diffusion needs --pc-ae")
    train(cfg, a.pc_ae)


if __name__ == "__main__":
    main()
