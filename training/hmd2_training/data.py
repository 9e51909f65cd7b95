"""Reads the tensors `hmd2 dataset` exports (see crates/hmd2-data/src/tensors.rs for the
layout). Nothing here recomputes a feature: head features, canonical frames and voxel grids come
from the Rust engine; this module only gathers, normalises and batches them.
"""
import json
import pathlib

import numpy as np
import torch

from .mirror import Mirror

VOXEL_SCALE = 0.1 / 255.0  # voxels_u8 → metres


class Split:
    """One split (train/val/test) of exported windows, memory-mapped."""

    def __init__(self, root, name: str):
        d = pathlib.Path(root) / name
        self.dir = d
        self.head = np.load(d / "head_features.npy", mmap_mode="r")        # [W, T, 18]
        self.motion = np.load(d / "motion_6d.npy", mmap_mode="r")          # [W, T, J*6]
        self.frame_index = np.load(d / "frame_index.npy", mmap_mode="r")   # [W, T]
        self.valid = np.load(d / "valid.npy", mmap_mode="r")               # [W, T]
        self.window_sequence = np.load(d / "window_sequence.npy")          # [W]
        self.voxels_u8 = np.load(d / "voxels_u8.npy", mmap_mode="r")       # [F, 10, 10, 10]
        self.bone_offsets = np.load(d / "bone_offsets.npy")                # [S, J, 3]
        self.sequences = json.loads((d / "sequences.json").read_text())
        self.skeleton = json.loads((d / "skeleton.json").read_text())
        self.pc_features = self.pc_features_mirrored = None
        pcf = d / "pc_features.npy"
        if pcf.exists():
            self.pc_features = np.load(pcf, mmap_mode="r")                  # [F, 128] float16
        pcm = d / "pc_features_mirrored.npy"
        if pcm.exists():
            self.pc_features_mirrored = np.load(pcm, mmap_mode="r")         # of the mirrored grids

    def __len__(self):
        return self.head.shape[0]

    @property
    def window(self):
        return self.head.shape[1]

    def voxels(self, rows, mirrored: bool = False):
        v = np.asarray(self.voxels_u8[rows], dtype=np.float32) * VOXEL_SCALE
        return torch.from_numpy(np.ascontiguousarray(Mirror.voxels(v)) if mirrored else v)


def normalization_stats(split: Split, max_windows: int = 4000, seed: int = 0):
    """Per-dimension mean/std of head features (and PC features when present) over valid frames
    of (a sample of) the split. Std is floored at 1e-3 so constant dimensions stay finite."""
    rng = np.random.default_rng(seed)
    idx = np.sort(rng.choice(len(split), size=min(max_windows, len(split)), replace=False))
    valid = np.asarray(split.valid[idx]).astype(bool)
    head = np.asarray(split.head[idx])[valid]
    stats = {"head_mean": head.mean(0), "head_std": np.maximum(head.std(0), 1e-3)}
    if split.pc_features is not None:
        rows = np.asarray(split.frame_index[idx])[valid]
        pc = np.asarray(split.pc_features[np.unique(rows)], dtype=np.float32)
        stats["pc_mean"], stats["pc_std"] = pc.mean(0), np.maximum(pc.std(0), 1e-3)
    return {k: v.astype(np.float32) for k, v in stats.items()}


def batch(split: Split, idx, stats, need_pc: bool, mirror: Mirror = None, flip=None):
    """Tensors for windows ``idx``: head (normalised), motion, valid, bone offsets, [pc (normalised)].
    With ``mirror``, the windows where ``flip`` [len(idx)] is true are mirrored left-right (mirror.py)."""
    order = np.argsort(np.asarray(idx), kind="stable")
    idx = np.asarray(idx)[order]
    head = np.asarray(split.head[idx])
    motion = np.array(split.motion[idx])
    offsets = split.bone_offsets[split.window_sequence[idx]].astype(np.float32)
    flip = np.zeros(len(idx), bool) if mirror is None or flip is None else np.asarray(flip, bool)[order]
    if flip.any():
        head[flip] = mirror.head_features(head[flip])
        motion[flip] = mirror.motion(motion[flip])
        offsets[flip] = mirror.offsets(offsets[flip])
    if "head_mean" in stats:
        head = (head - stats["head_mean"]) / stats["head_std"]
    out = {
        "head": torch.from_numpy(head),
        "motion": torch.from_numpy(motion),
        "valid": torch.from_numpy(np.asarray(split.valid[idx]).astype(np.float32)),
        # The subject's bone vectors per window [B, J, 3] (metres), for the position loss.
        "offsets": torch.from_numpy(offsets),
    }
    if need_pc:
        rows = np.asarray(split.frame_index[idx])
        pc = np.asarray(split.pc_features[rows.reshape(-1)], dtype=np.float32).reshape(*rows.shape, -1)
        if flip.any():
            pcm = split.pc_features_mirrored[rows[flip].reshape(-1)]
            pc[flip] = np.asarray(pcm, dtype=np.float32).reshape(int(flip.sum()), rows.shape[1], -1)
        out["pc"] = torch.from_numpy((pc - stats["pc_mean"]) / stats["pc_std"])
    return out
