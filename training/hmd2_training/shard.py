"""Cuts the tensors of `hmd2 dataset` (one folder per split) into shards of whole sequences,
``<out>/<split>/shard-00000/`` …, each a folder of the same layout (crates/hmd2-data/src/tensors.rs)
with its own voxel rows and sequences, which ``data.open_split`` reads as one split.

    python -m hmd2_training.shard --tensors ../data/bandai-v2/tensors --out ../data/bandai-v2/shards \
        --windows-per-shard 20000

Arrays are copied through memory maps in chunks, so converting needs little memory whatever the
size; PC features already encoded (``pc_features*.npy``) are cut with the voxel rows.
"""
import argparse
import json
import pathlib
import shutil

import numpy as np

WINDOW_ARRAYS = ["head_features.npy", "motion_6d.npy", "frame_index.npy", "valid.npy", "window_sequence.npy"]
ROW_ARRAYS = ["voxels_u8.npy", "pc_features.npy", "pc_features_mirrored.npy"]
CHUNK = 8192


def _copy(src, dst, lo, hi, subtract=0):
    a = np.load(src, mmap_mode="r")
    out = np.lib.format.open_memmap(dst, mode="w+", dtype=a.dtype, shape=(hi - lo,) + a.shape[1:])
    for s in range(lo, hi, CHUNK):
        e = min(hi, s + CHUNK)
        out[s - lo:e - lo] = np.asarray(a[s:e]) - subtract if subtract else a[s:e]
    out.flush()
    del out


def shard_split(src, dst, windows_per_shard: int):
    """Writes the shards of one split folder ``src`` into ``dst``; returns their folders."""
    src, dst = pathlib.Path(src), pathlib.Path(dst)
    sequences = json.loads((src / "sequences.json").read_text())
    wseq = np.load(src / "window_sequence.npy", mmap_mode="r")
    if len(wseq) and np.any(np.diff(np.asarray(wseq)) < 0):
        raise ValueError(f"{src}: windows are not grouped by sequence")
    # Whole sequences per shard, at least one, until the shard holds windows_per_shard windows.
    groups, cur, count = [], [], 0
    for i, s in enumerate(sequences):
        cur.append(i)
        count += s["windows"]
        if count >= windows_per_shard:
            groups.append(cur)
            cur, count = [], 0
    if cur:
        groups.append(cur)
    first_window = np.concatenate([[0], np.cumsum([s["windows"] for s in sequences])]).astype(np.int64)
    dst.mkdir(parents=True, exist_ok=True)
    out = []
    for k, g in enumerate(groups):
        d = dst / f"shard-{k:05d}"
        tmp = dst / f".shard-{k:05d}.tmp"
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        s0, s1 = g[0], g[-1] + 1
        w0, w1 = int(first_window[s0]), int(first_window[s1])
        r0 = int(sequences[s0]["first_voxel_row"])
        r1 = int(sequences[s1 - 1]["first_voxel_row"] + sequences[s1 - 1]["frames"])
        for name in WINDOW_ARRAYS:
            sub = r0 if name == "frame_index.npy" else s0 if name == "window_sequence.npy" else 0
            _copy(src / name, tmp / name, w0, w1, sub)
        for name in ROW_ARRAYS:
            if (src / name).exists():
                _copy(src / name, tmp / name, r0, r1)
        _copy(src / "bone_offsets.npy", tmp / "bone_offsets.npy", s0, s1)
        listing = [{**s, "first_voxel_row": s["first_voxel_row"] - r0} for s in sequences[s0:s1]]
        (tmp / "sequences.json").write_text(json.dumps(listing, indent=2))
        shutil.copy(src / "skeleton.json", tmp / "skeleton.json")
        shutil.rmtree(d, ignore_errors=True)
        tmp.rename(d)
        out.append(d)
    return out


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tensors", required=True, help="a tensors folder (train/, val/, test/)")
    p.add_argument("--out", required=True, help="the sharded tensors folder to write")
    p.add_argument("--windows-per-shard", type=int, default=20000)
    p.add_argument("--splits", nargs="+", default=["train", "val", "test"])
    a = p.parse_args()
    for name in a.splits:
        src = pathlib.Path(a.tensors) / name
        if not (src / "head_features.npy").exists():
            continue
        shards = shard_split(src, pathlib.Path(a.out) / name, a.windows_per_shard)
        print(f"{name}: {len(shards)} shards")


if __name__ == "__main__":
    main()
