"""Sharded tensors: the shards read back as the unsharded split, training on them computes the
same steps, epoch shuffling is deterministic across shards and ranks, and the loader's resident
memory does not grow with the data (1 shard against 3 shards of the same size)."""
import json
import pathlib
import shutil
import subprocess
import sys

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from conftest import ROOT, write_split, write_tensors
from hmd2_training.data import ShardedSplit, Split, batch, epoch_order, normalization_stats, open_split, rank_slice
from hmd2_training.mirror import Mirror
from hmd2_training.shard import shard_split


def test_shards_read_back_as_the_unsharded_split(tmp_path):
    src = write_split(tmp_path / "t" / "train", windows=40, sequences=7, seed=4)
    F = np.load(src / "voxels_u8.npy").shape[0]
    for k, name in enumerate(["pc_features.npy", "pc_features_mirrored.npy"]):
        np.save(src / name, np.random.default_rng(k).normal(size=(F, 16)).astype(np.float16))
    shards = shard_split(src, tmp_path / "s" / "train", windows_per_shard=11)
    assert len(shards) == 4  # 40 windows, 6 per sequence (5 for two): shards of 12, 12, 11, 5
    a, b = Split(tmp_path / "t", "train"), open_split(tmp_path / "s", "train")
    assert isinstance(b, ShardedSplit) and len(a) == len(b) and a.window == b.window
    idx = np.random.default_rng(1).permutation(len(a))[:17]
    for name in ("head", "motion", "frame_index", "valid", "window_sequence"):
        np.testing.assert_array_equal(getattr(a, name)[idx], getattr(b, name)[idx], err_msg=name)
    rows = np.random.default_rng(2).integers(0, a.voxels_u8.shape[0], 50)
    np.testing.assert_array_equal(a.voxels_u8[rows], b.voxels_u8[rows])
    np.testing.assert_array_equal(a.pc_features[rows], b.pc_features[rows])
    np.testing.assert_array_equal(a.motion[idx, 0], b.motion[idx, 0])
    assert a.sequences == b.sequences
    stats = normalization_stats(a)
    mirror = Mirror.from_split(a)
    flip = np.arange(17) % 2 == 0
    x, y = batch(a, idx, stats, True, mirror, flip), batch(b, idx, stats, True, mirror, flip)
    for k in x:
        np.testing.assert_array_equal(x[k].numpy(), y[k].numpy(), err_msg=k)
    with pytest.raises(IndexError):
        b.head[[len(b)]]


def test_training_on_shards_computes_the_same_steps(tmp_path):
    from hmd2_training.config import ModelConfig, TrainConfig
    from hmd2_training.train import train

    data = write_tensors(tmp_path / "t", seed=2)
    for split in ("train", "val"):
        shard_split(data / split, tmp_path / "s" / split, windows_per_shard=10)
    logs = {}
    for sampler in ("iid", "epoch"):
        for d in (data, tmp_path / "s"):
            out = tmp_path / f"run-{d.name}-{sampler}"
            train(TrainConfig(data=str(d), out=str(out), kind="diffusion_nopc", batch=6, max_steps=3, log_every=1,
                              mirror=0.5, position_loss=0.5, device="cpu", sampler=sampler,
                              model=ModelConfig(width=32, layers=1, heads=2, encoder_hidden=32, pc_dim=0)))
            logs[sampler, d.name] = [json.loads(l)["loss"] for l in (out / "log.jsonl").read_text().splitlines()]
    for sampler in ("iid", "epoch"):
        assert logs[sampler, data.name] == logs[sampler, "s"], sampler
    assert logs["iid", "s"] != logs["epoch", "s"]  # the sampler does change the batches


def test_epoch_order_is_a_deterministic_shuffle_across_ranks():
    n, B = 23, 8
    seen = np.concatenate([epoch_order(n, B, s, seed=3) for s in range(n)])  # 8 epochs' worth
    for e in range(B):
        assert sorted(seen[e * n:(e + 1) * n]) == list(range(n))  # each epoch: every window once
    assert not np.array_equal(seen[:n], seen[n:2 * n])               # epochs differ
    np.testing.assert_array_equal(epoch_order(n, B, 5, seed=3), epoch_order(n, B, 5, seed=3))
    assert not np.array_equal(epoch_order(n, B, 5, seed=3), epoch_order(n, B, 5, seed=4))
    # Two ranks' slices of each global batch cover it exactly, without overlap.
    for step in range(4):
        g = epoch_order(n, B, step, seed=3)
        parts = [g[slice(*rank_slice(B, r, 2))] for r in range(2)]
        np.testing.assert_array_equal(np.concatenate(parts), g)
    assert [rank_slice(11, r, 2) for r in range(2)] == [(0, 5), (5, 11)]


PROBE = r"""
import json, sys
import numpy as np
sys.path.insert(0, sys.argv[1])
from hmd2_training.data import batch, normalization_stats, open_split
from hmd2_training.mirror import Mirror

def mem():
    f = dict(l.split(":", 1) for l in open("/proc/self/status").read().splitlines())
    return {k: int(f[k].split()[0]) / 1024 for k in ("RssAnon", "RssFile", "VmHWM")}

base = mem()
split = open_split(sys.argv[2], "train")
if sys.argv[3] == "whole":  # the control: what reading the arrays whole would hold
    held = [np.array(getattr(s, n)) for s in getattr(split, "shards", [split])
            for n in ("head", "motion", "voxels_u8", "frame_index")]
stats = normalization_stats(split, max_windows=256)
mirror = Mirror.from_split(split, windows=256)
rng = np.random.default_rng(0)
peak = 0.0
for i in range(30):
    idx = rng.choice(len(split), size=32, replace=False)
    b = batch(split, idx, stats, False, mirror, rng.random(32) < 0.5)
    v = split.voxels(np.sort(np.asarray(split.frame_index[np.sort(idx)]).reshape(-1)))
    peak = max(peak, mem()["RssAnon"])
end = mem()
print(json.dumps({"windows": len(split), "anon_mb": peak - base["RssAnon"], "file_mb": end["RssFile"] - base["RssFile"]}))
"""


def probe(data, mode="mmap"):
    r = subprocess.run([sys.executable, "-c", PROBE, str(ROOT / "training"), str(data), mode],
                       capture_output=True, text=True, check=True, timeout=300)
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_resident_memory_does_not_grow_with_the_shards(tmp_path):
    # One shard of ~21 MB (1,200 windows of 16 frames, 9,600 voxel grids), then the same data 3×.
    one = tmp_path / "one" / "train"
    write_split(one / "shard-00000", windows=1200, window=16, sequences=24, seed=0)
    three = tmp_path / "three" / "train"
    for k in range(3):
        shutil.copytree(one / "shard-00000", three / f"shard-{k:05d}")
    size_mb = sum(p.stat().st_size for p in (one / "shard-00000").iterdir()) / 2 ** 20
    a, b = probe(one.parent), probe(three.parent)
    assert b["windows"] == 3 * a["windows"]
    # The process's own memory (anonymous pages: arrays, batches, statistics) stays flat. The
    # file-backed pages of the memory maps (reported, not bounded here) are the kernel's page
    # cache: clean, shared, dropped under memory pressure, and as many as the batches touched
    # (with the kernel's 64 KB fault-around), not as many as the data holds.
    assert b["anon_mb"] - a["anon_mb"] < 8, (a, b)
    # The control: the same probe holding the arrays in memory grows by ~2× a shard's arrays.
    w1, w3 = probe(one.parent, "whole"), probe(three.parent, "whole")
    assert w3["anon_mb"] - w1["anon_mb"] > 1.5 * 0.9 * size_mb, (w1, w3, size_mb)
