"""Shared helpers: a small synthetic tensor folder in the layout `hmd2 dataset` writes
(crates/hmd2-data/src/tensors.rs), for the tests of the trainer itself (golden steps, shards,
devices, DDP). Deterministic for a seed; seconds to write; no Rust build needed."""
import json
import pathlib

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]
KINEMATICS = ROOT / "tests" / "golden" / "kinematics.json"


def _rot6d_near_identity(rng, shape, scale=0.15):
    """6D rotations (first two columns of R) of small random rotations about identity: a pose
    family the mirror estimate (mirror.estimate_reflections) reads as left-right symmetric."""
    w = rng.normal(0, scale, shape + (3,))
    theta = np.linalg.norm(w, axis=-1, keepdims=True) + 1e-9
    k = w / theta
    K = np.zeros(shape + (3, 3))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -k[..., 2], k[..., 1], -k[..., 0]
    K = K - np.swapaxes(K, -1, -2)
    s, c = np.sin(theta)[..., None], np.cos(theta)[..., None]
    R = np.eye(3) + s * K + (1 - c) * (K @ K)
    return np.concatenate([R[..., :, 0], R[..., :, 1]], axis=-1)


def write_split(d, windows=48, window=16, sequences=6, seed=0, skeleton=None):
    """One split folder ``d`` with ``windows`` windows of ``window`` frames over ``sequences``
    sequences; the last window of each sequence is padded (valid = 0 at its end)."""
    d = pathlib.Path(d)
    d.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    sk = skeleton or json.loads(KINEMATICS.read_text())["skeleton"]
    names, parents = sk["names"], sk["parents"]
    J = len(names)
    per_seq = np.full(sequences, windows // sequences)
    per_seq[: windows % sequences] += 1
    wseq = np.repeat(np.arange(sequences), per_seq)
    frames_per_seq = per_seq * window // 2 + window // 2   # stride window/2
    first = np.concatenate([[0], np.cumsum(frames_per_seq)[:-1]])
    F = int(frames_per_seq.sum())
    head = rng.normal(0, 1, (windows, window, 18)).astype(np.float32)
    motion = _rot6d_near_identity(rng, (windows, window, J)).reshape(windows, window, J * 6).astype(np.float32)
    valid = np.ones((windows, window), np.uint8)
    index = np.zeros((windows, window), np.int64)
    for s in range(sequences):
        ws = np.flatnonzero(wseq == s)
        for k, w in enumerate(ws):
            start = k * window // 2
            rows = np.minimum(start + np.arange(window), frames_per_seq[s] - 1)
            index[w] = first[s] + rows
            if k == len(ws) - 1:
                valid[w, window - window // 4:] = 0
    offsets = (np.asarray(sk["offsets"], np.float32)[None] * rng.uniform(0.9, 1.1, (sequences, 1, 1))).astype(np.float32)
    np.save(d / "head_features.npy", head)
    np.save(d / "motion_6d.npy", motion)
    np.save(d / "frame_index.npy", index)
    np.save(d / "valid.npy", valid)
    np.save(d / "window_sequence.npy", wseq.astype(np.int64))
    np.save(d / "voxels_u8.npy", rng.integers(0, 256, (F, 10, 10, 10), dtype=np.uint8))
    np.save(d / "bone_offsets.npy", offsets)
    listing = [{"name": f"seq{seed}_{s}", "content": "walk", "style": "normal", "first_voxel_row": int(first[s]),
                "frames": int(frames_per_seq[s]), "windows": int(per_seq[s])} for s in range(sequences)]
    (d / "sequences.json").write_text(json.dumps(listing))
    (d / "skeleton.json").write_text(json.dumps({
        "name": sk["name"], "names": names, "parents": parents, "mean_offsets": sk["offsets"],
        "head_frame_xyzw": [0.0, 0.0, 0.0, 1.0], "groups": {"head": names.index("Head")}}))
    return d


def write_tensors(root, seed=0, windows=48, window=16):
    """``root/{train,val}``: a tensors folder like ``data/<build>/tensors``."""
    root = pathlib.Path(root)
    write_split(root / "train", windows=windows, window=window, seed=seed)
    write_split(root / "val", windows=max(8, windows // 4), window=window, sequences=3, seed=seed + 100)
    return root
