"""Training loops for the PC autoencoder, the HMD² denoiser (with or without the PC condition)
and the head-only regressor. Resumes from ``<out>/ckpt.pt`` when it exists, so a long run can
span sessions.

    python -m hmd2_training.train --kind pc_autoencoder --data data/tensors --out runs/pc_ae
    python -m hmd2_training.train --kind diffusion --data data/tensors --out runs/hmd2 --pc-ae runs/pc_ae --position-loss 0.5 --mirror 0.5 --ema 0.999 --snapshot-every 250
    python -m hmd2_training.train --kind diffusion_nopc --data data/tensors --out runs/hmd2_nopc
    python -m hmd2_training.train --kind regressor --data data/tensors --out runs/regressor
    python -m hmd2_training.train --kind motion_autoencoder --data data/tensors --out runs/motion_ae

Then ``python -m hmd2_training.select`` picks the snapshot with the best validation MPJPE.

Devices: ``--device auto|cpu|cuda`` (auto: CUDA when available); on CUDA the forward pass runs
under bf16 autocast (``--bf16 0`` for float32) and batches are copied from pinned memory. On the
CPU a step computes exactly what it computed before these options (tests/test_train_golden.py).

Many processes: under ``torchrun --nproc_per_node N … -m hmd2_training.train …`` (any number of
machines, ``--nnodes``) each rank trains a DistributedDataParallel copy of the model on its
contiguous part of every global batch of ``--batch`` windows (the same global batch and random
draws as one process would use), gradients are all-reduced, and rank 0 alone writes the log,
checkpoints and snapshots; every rank resumes from ``ckpt.pt``. Loss normalisations use the
global batch's valid-frame count, so N ranks compute the one-process gradient up to float
summation order (tests/test_ddp.py: 2 gloo ranks against 1 process).

Each call appends the phase it ran (configuration, steps and minutes from/to) to
``<out>/phases.jsonl``; ``config.json`` holds the latest phase's configuration (export reads it).
"""
import argparse
import contextlib
import copy
import dataclasses
import datetime
import json
import os
import pathlib
import time

import numpy as np
import torch
import torch.nn.functional as F

from . import diffusion as D
from .config import DiffusionConfig, ModelConfig, TrainConfig
from .data import Split, batch, epoch_order, normalization_stats, open_split, rank_slice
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


def masked_mean(x, valid, reduce=None):
    """Mean of x [B, T, ...] over valid frames. ``reduce`` (data-parallel ranks): maps this
    rank's count of valid values to the mean count over ranks, so that the ranks' losses average
    to the mean over the global batch."""
    w = valid.view(*valid.shape, *([1] * (x.dim() - 2)))
    count = w.sum() * x[0, 0].numel()
    if reduce is not None:
        count = reduce(count)
    return (x * w).sum() / count.clamp(min=1)


def motion_loss(pred, target, valid, velocity_weight: float, l1: bool = False,
                position_weight: float = 0.0, skeleton=None, offsets=None, reduce=None):
    """Rotation loss (+ frame-to-frame rotation differences) on 6D, plus, with ``position_weight``,
    the mean Euclidean error of the FK joints relative to the head joint (m): the stitched body's
    MPJPE, since stitching puts the head where it was measured."""
    err = (pred - target).abs() if l1 else (pred - target) ** 2
    loss = masked_mean(err, valid, reduce)
    if velocity_weight:
        dv = (pred[:, 1:] - pred[:, :-1]) - (target[:, 1:] - target[:, :-1])
        dv = dv.abs() if l1 else dv ** 2
        loss = loss + velocity_weight * masked_mean(dv, valid[:, 1:] * valid[:, :-1], reduce)
    if position_weight:
        parents, head = skeleton["parents"], skeleton["groups"]["head"]
        p = joint_positions_torch(parents, offsets, pred)
        q = joint_positions_torch(parents, offsets, target)
        d = (p - p[:, :, head:head + 1]) - (q - q[:, :, head:head + 1])
        loss = loss + position_weight * masked_mean((d.square().sum(-1) + 1e-8).sqrt(), valid, reduce)
    return loss


class Ranks:
    """The data-parallel group torchrun starts (RANK/WORLD_SIZE/LOCAL_RANK in the environment);
    one process without it."""

    def __init__(self, device: torch.device):
        self.world = int(os.environ.get("WORLD_SIZE", "1"))
        self.rank = int(os.environ.get("RANK", "0"))
        self.device = device  # where collective tensors live (NCCL takes CUDA tensors only)
        self.dist = None
        if self.world > 1:
            import torch.distributed as dist
            if not dist.is_initialized():
                dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
            self.dist = dist

    def barrier(self):
        if self.dist:
            self.dist.barrier()

    def mean(self, x):
        """The mean over ranks of a tensor (a copy; no gradient)."""
        if not self.dist:
            return x
        y = x.detach().clone()
        self.dist.all_reduce(y)
        return y / self.world

    def broadcast_float(self, v: float) -> float:
        """Rank 0's value of ``v`` (wall-clock decisions must agree across ranks)."""
        if not self.dist:
            return v
        t = torch.tensor([v], dtype=torch.float64, device=self.device)
        self.dist.broadcast(t, 0)
        return float(t)


def resolve_device(name: str, local_rank: int = 0) -> torch.device:
    """``auto``: CUDA when available, else the CPU."""
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cuda":
        if not torch.cuda.is_available():
            raise SystemExit("--device cuda: no CUDA device is visible to PyTorch")
        torch.cuda.set_device(local_rank % torch.cuda.device_count())
        return torch.device("cuda", local_rank % torch.cuda.device_count())
    if name != "cpu":
        raise SystemExit(f"--device {name}: expected auto, cpu or cuda")
    return torch.device("cpu")


class _AEForward(torch.nn.Module):
    """The PC autoencoder's training forward (closeness logits), as a module DDP can wrap."""

    def __init__(self, ae):
        super().__init__()
        self.ae = ae

    def forward(self, v):
        return self.ae.decode_closeness(self.ae.encode(v))


@torch.no_grad()
def encode_pc_features(ae: PCAutoencoder, split, chunk: int = 256, mirrored: bool = False, device=None):
    """Writes ``pc_features.npy`` [F, 128] float16 for every voxel row of the split (with
    ``mirrored``, ``pc_features_mirrored.npy``: the features of the left-right mirrored grids).
    Chunks of 256 grids keep the conv activations in cache: 3.1 s per 4,096 grids against 4.6 s
    in one chunk of 4,096 (one thread, AMD EPYC, session 10)."""
    if hasattr(split, "shards"):
        for s in split.shards:
            if (s.pc_features_mirrored if mirrored else s.pc_features) is None:
                encode_pc_features(ae, s, chunk, mirrored, device)
        split.load_pc_features()
        return
    ae.eval()
    device = device or torch.device("cpu")
    F_ = split.voxels_u8.shape[0]
    path = split.dir / ("pc_features_mirrored.npy" if mirrored else "pc_features.npy")
    out = np.lib.format.open_memmap(path, mode="w+", dtype=np.float16, shape=(F_, ae.encoder[-3].out_channels))
    for s in range(0, F_, chunk):
        v = split.voxels(np.arange(s, min(s + chunk, F_)), mirrored).to(device)
        out[s:s + chunk] = ae.encode(v).cpu().numpy().astype(np.float16)
    out.flush()
    setattr(split, "pc_features_mirrored" if mirrored else "pc_features", np.load(path, mmap_mode="r"))


def train(cfg: TrainConfig, pc_ae_dir=None):
    torch.set_num_threads(cfg.threads)
    device = resolve_device(cfg.device, int(os.environ.get("LOCAL_RANK", "0")))
    ranks = Ranks(device)
    amp = device.type == "cuda" and bool(cfg.bf16)
    torch.manual_seed(cfg.seed)
    out = pathlib.Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    ranks.barrier()
    train_split, val_split = open_split(cfg.data, "train"), open_split(cfg.data, "val")
    cfg.model.window = train_split.window
    cfg.model.n_joints = len(train_split.skeleton["names"])
    if cfg.kind in ("diffusion_nopc", "regressor", "motion_autoencoder"):
        cfg.model.pc_dim = 0
    need_pc = cfg.kind == "diffusion"
    extra_dirs = [cfg.extra_data] if isinstance(cfg.extra_data, str) else list(cfg.extra_data)
    extra_dirs = [d for d in extra_dirs if d] if cfg.extra_fraction > 0 else []
    extra_splits = [open_split(d, "train") for d in extra_dirs]
    for d, s in zip(extra_dirs, extra_splits):
        if s.skeleton["names"] != train_split.skeleton["names"]:
            raise SystemExit(f"{d}: its skeleton differs from {cfg.data}'s")
    if need_pc:
        # The PC features are encoded once, by rank 0, and memory-mapped by every rank.
        ae = PCAutoencoder(cfg.model.pc_dim)
        ae.load_state_dict(torch.load(pathlib.Path(pc_ae_dir) / "model.pt", map_location="cpu"))
        ae.to(device)
        todo = [(s, False) for s in [train_split, val_split] if s.pc_features is None]
        todo += [(train_split, True)] if cfg.mirror > 0 and train_split.pc_features_mirrored is None else []
        for s in extra_splits:
            todo += [(s, False)] if s.pc_features is None else []
            todo += [(s, True)] if cfg.mirror > 0 and s.pc_features_mirrored is None else []
        if ranks.rank == 0:
            for s, m in todo:
                encode_pc_features(ae, s, mirrored=m, device=device)
        ranks.barrier()
        for s, _ in todo:
            s.load_pc_features()
    # Windows per batch from each split: the extra ones share round(extra_fraction · batch) evenly.
    n_extra = round(cfg.extra_fraction * cfg.batch) if extra_splits else 0
    per_split = [(train_split, cfg.batch - n_extra)] + [
        (s, n_extra // len(extra_splits) + (i < n_extra % len(extra_splits))) for i, s in enumerate(extra_splits)]
    # Left-right mirroring of a fraction cfg.mirror of the training windows (mirror.py).
    mirror = Mirror.from_split(train_split) if cfg.mirror > 0 else None
    for s, n in per_split:
        if 0 < n < ranks.world:
            raise SystemExit(f"{s.dir}: {n} windows per batch cannot be shared by {ranks.world} ranks")
    model = build_model(cfg).to(device)
    # The exponential moving average of the weights (DiT/EDGE keep one): what model.pt and the
    # snapshots hold when cfg.ema > 0, because single checkpoints fluctuate.
    ema = copy.deepcopy(model).requires_grad_(False) if cfg.ema > 0 else None
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    step, elapsed = 0, 0.0
    ckpt = out / "ckpt.pt"
    if ckpt.exists():
        st = torch.load(ckpt, weights_only=False, map_location=device)
        model.load_state_dict(st["model"]), opt.load_state_dict(st["opt"])
        if ema is not None:
            ema.load_state_dict(st.get("ema", st["model"]))
        step, elapsed = st["step"], st["elapsed"]
        if ranks.rank == 0:
            print(f"resumed at step {step}")
    step0, elapsed0 = step, elapsed
    # What the forward pass runs through: the model, or its DistributedDataParallel wrapper.
    net = _AEForward(model) if cfg.kind == "pc_autoencoder" else model
    if ranks.world > 1:
        from torch.nn.parallel import DistributedDataParallel
        for p in model.parameters():
            if p.numel() == 0:
                p.requires_grad_(False)  # the empty null_pc/null_image of a model without that input
        net = DistributedDataParallel(net, device_ids=[device.index] if device.type == "cuda" else None)
    plain = net.module if ranks.world > 1 else net
    reduce = ranks.mean if ranks.world > 1 else None
    stats = normalization_stats(train_split) if cfg.kind not in ("pc_autoencoder", "motion_autoencoder") else {}
    alphas = torch.tensor(D.cosine_alphas_cumprod(cfg.diffusion.train_steps, cfg.diffusion.cosine_s),
                          dtype=torch.float32).to(device)
    rng = np.random.default_rng(cfg.seed + step)
    log = open(out / "log.jsonl", "a") if ranks.rank == 0 else None
    t_start = time.time() - elapsed
    pin = device.type == "cuda"

    def dev(x):
        return x.pin_memory().to(device, non_blocking=True) if pin else x

    def randn(*shape):
        return torch.randn(*shape, device=device)

    def loss_on(split, idx, train_mode: bool):
        # Every rank draws the random numbers of the whole global batch (in the order one process
        # draws them) and uses its slice [lo, hi) of the windows sorted by index.
        n = len(idx)
        lo, hi = rank_slice(n, ranks.rank, ranks.world)
        module = net if train_mode else plain

        def fwd(*args):
            # bf16 autocast around the forward pass only; the losses are computed in float32.
            with torch.autocast(device_type="cuda", dtype=torch.bfloat16, enabled=amp):
                return module(*args).float()

        return loss_of(split, idx, n, lo, hi, fwd, train_mode)

    def loss_of(split, idx, n, lo, hi, fwd, train_mode):
        if cfg.kind == "pc_autoencoder":
            rows = rng.integers(0, split.voxels_u8.shape[0], size=n)
            v = dev(split.voxels(np.sort(rows)[lo:hi]))
            # MSE of closeness (0.1 − d)/0.1, i.e. of distances in units of 0.1 m.
            target = model.closeness(v)
            if reduce is None:
                return F.mse_loss(fwd(v), target)
            return F.mse_loss(fwd(v), target, reduction="sum") / reduce(torch.tensor(float(target.numel()), device=device))
        flip = rng.random(n) < cfg.mirror if (train_mode and mirror is not None) else None
        order = np.argsort(np.asarray(idx), kind="stable")
        idx = np.asarray(idx)[order][lo:hi]
        flip = flip[order][lo:hi] if flip is not None else None
        b = {k: dev(v) for k, v in batch(split, idx, stats, need_pc, mirror, flip).items()}
        B, T = n, b["motion"].shape[1]
        if cfg.kind == "motion_autoencoder":
            return motion_loss(fwd(b["motion"]), b["motion"], b["valid"], 0.0, reduce=reduce)
        if cfg.kind == "regressor":
            return motion_loss(fwd(b["head"]), b["motion"], b["valid"], cfg.velocity_loss, l1=True,
                               position_weight=cfg.position_loss, skeleton=split.skeleton, offsets=b["offsets"],
                               reduce=reduce)
        t = rng.integers(0, cfg.diffusion.train_steps, size=B)
        focus = rng.random(B) < cfg.t_focus
        t[focus] = rng.integers(cfg.t_focus_from, cfg.diffusion.train_steps, size=int(focus.sum()))
        t = torch.from_numpy(t[lo:hi]).to(device)
        noise = randn(B, *b["motion"].shape[1:])[lo:hi]
        x_t = D.q_sample(b["motion"], t, alphas, noise)
        keep_pc = (rng.random(B) >= (cfg.cond_drop_pc if train_mode else 0)).astype(np.float32)
        keep_pc = torch.from_numpy(keep_pc[lo:hi]).to(device)
        pc = b.get("pc", torch.zeros(hi - lo, T, 0, device=device))
        if train_mode and cfg.pc_noise > 0:
            pc = pc + cfg.pc_noise * randn(B, *pc.shape[1:])[lo:hi]
        Bl = hi - lo
        x0 = fwd(x_t, t.float(), b["head"], pc, keep_pc, torch.zeros(Bl, T, 0, device=device),
                 torch.zeros(Bl, device=device))
        return motion_loss(x0, b["motion"], b["valid"], cfg.velocity_loss, l1=bool(cfg.l1_loss),
                           position_weight=cfg.position_loss, skeleton=split.skeleton, offsets=b["offsets"],
                           reduce=reduce)

    def lr_at(minutes: float) -> float:
        # Time-based, not step-based: on a shared CPU the steps a budget buys are unknown in advance.
        if cfg.decay_from_minutes < 0 or minutes <= cfg.decay_from_minutes:
            return cfg.lr
        frac = min(1.0, (minutes - cfg.decay_from_minutes) / max(1e-6, cfg.max_minutes - cfg.decay_from_minutes))
        return cfg.lr * (cfg.lr_final_frac + (1 - cfg.lr_final_frac) * 0.5 * (1 + np.cos(np.pi * frac)))

    def draw(split, n):
        if cfg.sampler == "epoch":
            # Without replacement within an epoch; a pure function of (seed, step) per split.
            return epoch_order(len(split), n, step, cfg.seed + 7919 * per_split_index[id(split)])
        return rng.choice(len(split), size=n, replace=False)

    per_split_index = {id(s): i for i, (s, _) in enumerate(per_split)}
    if ranks.rank == 0:
        started = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    while True:
        # Wall-clock decisions (stop, lr) are rank 0's, so that every rank takes the same ones.
        seconds = ranks.broadcast_float(time.time() - t_start)
        if not (step < cfg.max_steps and seconds < cfg.max_minutes * 60):
            break
        net.train()
        for g in opt.param_groups:
            g["lr"] = lr_at(seconds / 60)
        loss = 0.0
        if ranks.world == 1:
            for split, n in per_split:
                if n > 0:
                    loss = loss + loss_on(split, draw(split, n), True) * (n / cfg.batch)
            opt.zero_grad(set_to_none=True)
            loss.backward()
        else:
            # DDP takes one forward per backward: a backward per split, gradients accumulated
            # locally (no_sync) and all-reduced with the last.
            opt.zero_grad(set_to_none=True)
            parts = [(split, n) for split, n in per_split if n > 0]
            for i, (split, n) in enumerate(parts):
                with net.no_sync() if i < len(parts) - 1 else contextlib.nullcontext():
                    part = loss_on(split, draw(split, n), True) * (n / cfg.batch)
                    part.backward()
                loss = loss + part.detach()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        if ema is not None:
            ema_update(ema, model, cfg.ema)
        step += 1
        if step % cfg.log_every == 0 or step == 1:
            rec = {"step": step, "loss": float(ranks.mean(loss.detach())), "minutes": (time.time() - t_start) / 60,
                   "lr": opt.param_groups[0]["lr"]}
            if step % cfg.val_every == 0 or step == 1:
                net.eval()
                with torch.no_grad():
                    vidx = np.random.default_rng(1).choice(len(val_split), size=min(2 * cfg.batch, len(val_split)), replace=False)
                    rec["val_loss"] = float(ranks.mean(loss_on(val_split, vidx, False)))
            if ranks.rank == 0:
                print(json.dumps(rec), flush=True)
                log.write(json.dumps(rec) + "\n")
                log.flush()
        if step % cfg.ckpt_every == 0 and ranks.rank == 0:
            save(model, opt, step, time.time() - t_start, cfg, stats, out, ema)
        if cfg.snapshot_every and step % cfg.snapshot_every == 0 and ranks.rank == 0:
            # For model selection / weight averaging on the validation split (select.py).
            (out / "snapshots").mkdir(exist_ok=True)
            torch.save(cpu_state(ema if ema is not None else model), out / "snapshots" / f"{step}.pt")
    if ranks.rank == 0:
        save(model, opt, step, time.time() - t_start, cfg, stats, out, ema)
        phase = {"started": started, "kind": cfg.kind, "from_step": step0, "to_step": step,
                 "from_minutes": round(elapsed0 / 60, 3), "to_minutes": round((time.time() - t_start) / 60, 3),
                 "world_size": ranks.world, "device": device.type, "bf16": amp, "config": cfg.to_dict()}
        with open(out / "phases.jsonl", "a") as f:
            f.write(json.dumps(phase) + "\n")
        log.close()
    ranks.barrier()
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


def cpu_state(module):
    """The state dict with every tensor on the CPU (a GPU run's files load anywhere)."""
    return {k: v.cpu() for k, v in module.state_dict().items()}


def _cpu(obj):
    if torch.is_tensor(obj):
        return obj.cpu()
    if isinstance(obj, dict):
        return {k: _cpu(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_cpu(v) for v in obj]
    return obj


def save(model, opt, step, elapsed, cfg, stats, out: pathlib.Path, ema=None):
    tmp = out / "ckpt.pt.tmp"
    state = {"model": cpu_state(model), "opt": _cpu(compact_optimizer_state(opt.state_dict())), "step": step,
             "elapsed": elapsed}
    if ema is not None:
        state["ema"] = cpu_state(ema)
    torch.save(state, tmp)
    tmp.replace(out / "ckpt.pt")
    torch.save(cpu_state(ema if ema is not None else model), out / "model.pt")
    (out / "config.json").write_text(json.dumps(cfg.to_dict(), indent=2))
    np.savez(out / "stats.npz", **stats)


def parser():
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
        if f.name in ("width", "layers", "heads", "dropout"):
            p.add_argument("--" + f.name, type=type(f.default), default=f.default)
    p.add_argument("--sample-steps", type=int, default=DiffusionConfig.sample_steps)
    p.add_argument("--device", default=TrainConfig.device, choices=["auto", "cpu", "cuda"],
                   help="auto: CUDA when available (bf16 autocast there unless --bf16 0)")
    p.add_argument("--sampler", default=TrainConfig.sampler, choices=["iid", "epoch"],
                   help="iid: each batch drawn afresh (the shipped runs); epoch: every window once per epoch")
    return p


def main():
    p = parser()
    a = p.parse_args()
    model = ModelConfig(width=a.width, layers=a.layers, heads=a.heads, dropout=a.dropout)
    cfg = TrainConfig(data=a.data, out=a.out, kind=a.kind, model=model, extra_data=a.extra_data,
                      device=a.device, sampler=a.sampler,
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
