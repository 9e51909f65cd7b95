"""Reads the tensors `hmd2 dataset` exports (see crates/hmd2-data/src/tensors.rs for the
layout). Nothing here recomputes a feature: head features, canonical frames and voxel grids come
from the Rust engine; this module only gathers, normalises and batches them.

A split is either one folder (``tensors/train/head_features.npy`` …, what `hmd2 dataset`
writes) or shards: ``tensors/train/shard-00000/``, ``shard-00001/`` …, each shard a folder of the
same layout holding whole sequences (``python -m hmd2_training.shard`` cuts a folder into shards).
Every array is memory-mapped (``np.load(mmap_mode="r")``): a batch reads its windows' rows from
disk, so the process's own (anonymous) memory does not grow with the data or the number of
shards (tests/test_shards.py measures it). :func:`open_split` picks the reader.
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
        self.window_sequence = np.load(d / "window_sequence.npy", mmap_mode="r")  # [W]
        self.voxels_u8 = np.load(d / "voxels_u8.npy", mmap_mode="r")       # [F, 10, 10, 10]
        self.bone_offsets = np.load(d / "bone_offsets.npy", mmap_mode="r")  # [S, J, 3]
        self.skeleton = json.loads((d / "skeleton.json").read_text())
        self._sequences = None
        self.load_pc_features()

    def load_pc_features(self):
        """(Re)opens ``pc_features.npy`` / ``pc_features_mirrored.npy`` where they exist."""
        d = self.dir
        self.pc_features = self.pc_features_mirrored = None
        pcf = d / "pc_features.npy"
        if pcf.exists():
            self.pc_features = np.load(pcf, mmap_mode="r")                  # [F, 128] float16
        pcm = d / "pc_features_mirrored.npy"
        if pcm.exists():
            self.pc_features_mirrored = np.load(pcm, mmap_mode="r")         # of the mirrored grids

    @property
    def sequences(self):
        """sequences.json (read on first use)."""
        if self._sequences is None:
            self._sequences = json.loads((self.dir / "sequences.json").read_text())
        return self._sequences

    def __len__(self):
        return self.head.shape[0]

    @property
    def window(self):
        return self.head.shape[1]

    def voxels(self, rows, mirrored: bool = False):
        v = np.asarray(self.voxels_u8[rows], dtype=np.float32) * VOXEL_SCALE
        return torch.from_numpy(np.ascontiguousarray(Mirror.voxels(v)) if mirrored else v)


class _Concat:
    """Rows of several memory-mapped arrays as one (read-only; fancy indexing by rows, as the
    trainer uses them). ``add`` [n_parts]: added to each part's values (global voxel rows or
    sequence indices in place of a shard's local ones)."""

    def __init__(self, parts, add=None):
        self.parts = parts
        self.starts = np.concatenate([[0], np.cumsum([p.shape[0] for p in parts])]).astype(np.int64)
        self.add = add
        self.shape = (int(self.starts[-1]),) + tuple(parts[0].shape[1:])
        self.dtype = parts[0].dtype

    def __len__(self):
        return self.shape[0]

    def __getitem__(self, key):
        rest = ()
        if isinstance(key, tuple):
            key, rest = key[0], key[1:]
        if isinstance(key, slice):
            key = np.arange(*key.indices(self.shape[0]))
        scalar = np.ndim(key) == 0
        idx = np.atleast_1d(np.asarray(key, dtype=np.int64))
        idx = np.where(idx < 0, idx + self.shape[0], idx)
        if idx.size and (idx.min() < 0 or idx.max() >= self.shape[0]):
            raise IndexError(f"row out of range 0..{self.shape[0]}")
        part = np.searchsorted(self.starts, idx, side="right") - 1
        first = np.asarray(self.parts[0][(idx[:0],) + rest])
        out = np.empty((len(idx),) + first.shape[1:], dtype=first.dtype)
        for k in np.unique(part):
            m = part == k
            v = np.asarray(self.parts[k][(idx[m] - self.starts[k],) + rest])
            out[m] = v + self.add[k] if self.add is not None else v
        return out[0] if scalar else out


class ShardedSplit:
    """One split stored as shards ``<root>/<name>/shard-*/`` (each a :class:`Split` folder of
    whole sequences): the same interface as :class:`Split` over the concatenated windows, voxel
    rows and sequences, in shard-name order."""

    def __init__(self, root, name: str):
        self.dir = pathlib.Path(root) / name
        dirs = sorted(p for p in self.dir.glob("shard-*") if p.is_dir())
        if not dirs:
            raise FileNotFoundError(f"{self.dir}: no head_features.npy and no shard-*/ folders")
        self.shards = [Split(p.parent, p.name) for p in dirs]
        self.skeleton = self.shards[0].skeleton
        for s in self.shards[1:]:
            if s.skeleton["names"] != self.skeleton["names"] or s.window != self.shards[0].window:
                raise ValueError(f"{s.dir}: its skeleton or window differs from {self.shards[0].dir}'s")
        rows = np.cumsum([0] + [s.voxels_u8.shape[0] for s in self.shards])[:-1]
        seqs = np.cumsum([0] + [s.bone_offsets.shape[0] for s in self.shards])[:-1]
        cat = lambda name, add=None: _Concat([getattr(s, name) for s in self.shards], add)
        self.head, self.motion, self.valid = cat("head"), cat("motion"), cat("valid")
        self.frame_index = cat("frame_index", rows)
        self.window_sequence = cat("window_sequence", seqs)
        self.voxels_u8, self.bone_offsets = cat("voxels_u8"), cat("bone_offsets")
        self._refresh_pc()

    def _refresh_pc(self):
        have = lambda n: all(getattr(s, n) is not None for s in self.shards)
        self.pc_features = _Concat([s.pc_features for s in self.shards]) if have("pc_features") else None
        self.pc_features_mirrored = (_Concat([s.pc_features_mirrored for s in self.shards])
                                     if have("pc_features_mirrored") else None)

    def load_pc_features(self):
        for s in self.shards:
            s.load_pc_features()
        self._refresh_pc()

    @property
    def sequences(self):
        out = []
        for s, first in zip(self.shards, np.cumsum([0] + [s.voxels_u8.shape[0] for s in self.shards])):
            out += [{**q, "first_voxel_row": q["first_voxel_row"] + int(first)} for q in s.sequences]
        return out

    def __len__(self):
        return self.head.shape[0]

    @property
    def window(self):
        return self.head.shape[1]

    def voxels(self, rows, mirrored: bool = False):
        v = np.asarray(self.voxels_u8[rows], dtype=np.float32) * VOXEL_SCALE
        return torch.from_numpy(np.ascontiguousarray(Mirror.voxels(v)) if mirrored else v)


def open_split(root, name: str):
    """The split ``<root>/<name>``: a :class:`Split` when it is one folder, else its shards."""
    d = pathlib.Path(root) / name
    return Split(root, name) if (d / "head_features.npy").exists() else ShardedSplit(root, name)


def epoch_order(n: int, batch: int, step: int, seed: int) -> np.ndarray:
    """The windows of global batch ``step`` (0-based) under epoch shuffling: every epoch is a
    permutation of the ``n`` windows drawn from (seed, epoch), cut into consecutive batches that
    run on across epoch ends. A pure function of its arguments, so it is the same for any number
    of shards (global window indices) and ranks (each takes its slice, :func:`rank_slice`), and a
    resumed run continues where it stopped without any saved sampler state."""
    out, got, pos = [], 0, step * batch
    while got < batch:
        epoch, k = divmod(pos, n)
        take = min(batch - got, n - k)
        out.append(np.random.default_rng([seed, epoch]).permutation(n)[k:k + take])
        got, pos = got + take, pos + take
    return np.concatenate(out)


def rank_slice(n: int, rank: int, world: int):
    """(lo, hi): rank ``rank``'s contiguous part of a global batch of ``n`` (sizes differ by ≤ 1)."""
    return rank * n // world, (rank + 1) * n // world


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
