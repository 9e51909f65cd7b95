#!/usr/bin/env python3
"""Side-by-side: hmd2-voxel's CPU grid path against the SciPy `cKDTree` approach a Python user
would write, on the same scenes and frames, in one run.

    .venv/bin/python crates/hmd2-voxel/bench/scipy_compare.py [--scenes aria building:100000 ...]

For each scene it runs `cargo run --release --example bench_frames` (which times the Rust paths
and exports the scene points, the per-frame cubes — centre and heading, computed by hmd2-core's
heading definition — and the Rust values), then times SciPy on exactly those inputs:

* **cKDTree** (the reference): one `cKDTree` over all scene points, built once; per frame the
  1000 voxel centres `c + R_yaw · o` are queried for the nearest point with
  `distance_upper_bound=0.1`, and the distances clipped at 0.1. That is what a Python user
  writes, and it is exact: the outermost voxel centres are 0.1 m inside the cube's faces, so a
  point outside the cube is more than 0.1 m from every centre — it can never beat the truncation.
* **cKDTree + cube filter** (the definition, literally): the same tree queried for the k = 4
  nearest, neighbours outside the cube (yaw frame, |coordinate| > 1 m) dropped, and the query
  repeated with 2k for voxels whose k neighbours were all outside. Slower; timed and compared
  to show the two agree.

Both are compared with the Rust values (max |diff| printed; ≤ 1e-6 expected: SciPy computes in
f64 from the same f32 inputs).

Per-frame timings are single-threaded (`workers=1`) medians over all frames, best of `--reps`
passes; batch timings query all frames at once with `workers=-1` (all cores), like the Rust
batch path (rayon, all cores).
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

ROOT = Path(__file__).resolve().parents[3]
OFFSETS = np.array([-0.9, -0.7, -0.5, -0.3, -0.1, 0.1, 0.3, 0.5, 0.7, 0.9], dtype=np.float32).astype(np.float64)
# [1000, 3] yaw-frame voxel offsets, [i][j][k] with k fastest.
GRID = np.stack(np.meshgrid(OFFSETS, OFFSETS, OFFSETS, indexing="ij"), axis=-1).reshape(1000, 3)


def run_rust(scene, frames, reps, out_dir):
    cmd = [
        "cargo", "run", "--release", "-q", "-p", "hmd2-voxel", "--example", "bench_frames", "--",
        "--scene", scene, "--frames", str(frames), "--reps", str(reps), "--export", str(out_dir),
    ]
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=False)
    if res.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed:\n{res.stderr}")
    line = [l for l in res.stdout.splitlines() if l.startswith("{")][-1]
    return json.loads(line)


def centres_of(cube):
    """Voxel centres (world, f64) of one frame: c + R_yaw · o."""
    c, (hc, hs) = cube[:3], cube[3:5]
    ox, oy, oz = GRID[:, 0], GRID[:, 1], GRID[:, 2]
    return np.stack([c[0] + hc * ox - hs * oy, c[1] + hs * ox + hc * oy, c[2] + oz], axis=1)


def inside(points_xyz, cube):
    """Whether points (…, 3) are inside the frame's cube (yaw frame, borders included)."""
    d = points_xyz - cube[:3]
    hc, hs = cube[3], cube[4]
    u = hc * d[..., 0] + hs * d[..., 1]
    w = -hs * d[..., 0] + hc * d[..., 1]
    return (np.abs(u) <= 1.0) & (np.abs(w) <= 1.0) & (np.abs(d[..., 2]) <= 1.0)


def exact_frame(tree, points, cube, k=4, workers=1):
    """The definition with cKDTree: nearest point inside the cube, truncated at 0.1 m."""
    q = centres_of(cube)
    out = np.full(1000, 0.1)
    todo = np.arange(1000)
    while todo.size:
        d, idx = tree.query(q[todo], k=k, distance_upper_bound=0.1, workers=workers)
        found = np.isfinite(d)
        pts = points[np.minimum(idx, len(points) - 1)]
        ok = found & inside(pts, cube)
        best = np.where(ok, d, np.inf).min(axis=1)
        out[todo] = np.minimum(best, 0.1)
        # All k within 0.1 m but none inside: a farther point may be inside; look further.
        again = found.all(axis=1) & ~ok.any(axis=1)
        todo, k = todo[again], k * 2
    return out


def naive_frame(tree, cube, workers=1):
    d, _ = tree.query(centres_of(cube), k=1, distance_upper_bound=0.1, workers=workers)
    return np.minimum(d, 0.1)


def naive_batch(tree, cubes):
    """All frames' centres in one query on all cores."""
    q = np.concatenate([centres_of(c) for c in cubes])
    d, _ = tree.query(q, k=1, distance_upper_bound=0.1, workers=-1)
    return np.minimum(d, 0.1).reshape(len(cubes), 1000)


def exact_batch(tree, points, cubes, k=4):
    """All frames in one query (workers=-1), then the same cube filter, vectorised."""
    f = len(cubes)
    q = np.concatenate([centres_of(c) for c in cubes])
    d, idx = tree.query(q, k=k, distance_upper_bound=0.1, workers=-1)
    d, idx = d.reshape(f, 1000, k), idx.reshape(f, 1000, k)
    found = np.isfinite(d)
    pts = points[np.minimum(idx, len(points) - 1)]  # [f, 1000, k, 3]
    dd = pts - cubes[:, None, None, :3]
    hc, hs = cubes[:, 3][:, None, None], cubes[:, 4][:, None, None]
    u = hc * dd[..., 0] + hs * dd[..., 1]
    w = -hs * dd[..., 0] + hc * dd[..., 1]
    ok = found & (np.abs(u) <= 1) & (np.abs(w) <= 1) & (np.abs(dd[..., 2]) <= 1)
    out = np.minimum(np.where(ok, d, np.inf).min(axis=2), 0.1)
    again = found.all(axis=2) & ~ok.any(axis=2)
    for fi, vi in zip(*np.nonzero(again)):  # rare: redo those voxels exactly
        out[fi, vi] = exact_frame(tree, points, cubes[fi], k=2 * k)[vi]
    return out


def time_per_frame(fn, cubes, reps):
    best = np.inf
    for _ in range(reps):
        ts = np.empty(len(cubes))
        for n, c in enumerate(cubes):
            t = time.perf_counter()
            fn(c)
            ts[n] = time.perf_counter() - t
        best = min(best, float(np.median(ts)))
    return best * 1e6


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", nargs="+", default=["aria", "building:10000", "building:100000", "building:1000000"])
    ap.add_argument("--frames", type=int, default=3000, help="frames of the synthetic walks")
    ap.add_argument("--reps", type=int, default=3)
    args = ap.parse_args()

    rows = []
    for scene in args.scenes:
        with tempfile.TemporaryDirectory() as tmp:
            rust = run_rust(scene, args.frames, args.reps, tmp)
            points = np.load(os.path.join(tmp, "points.npy")).astype(np.float64)
            cubes = np.load(os.path.join(tmp, "cubes.npy")).astype(np.float64)
            ours = np.load(os.path.join(tmp, "values.npy")).reshape(len(cubes), 1000).astype(np.float64)
        t = time.perf_counter()
        tree = cKDTree(points)
        build_ms = (time.perf_counter() - t) * 1e3

        naive = np.stack([naive_frame(tree, c) for c in cubes])
        exact = np.stack([exact_frame(tree, points, c) for c in cubes])
        naive_us = time_per_frame(lambda c: naive_frame(tree, c), cubes, args.reps)
        exact_us = time_per_frame(lambda c: exact_frame(tree, points, c), cubes, args.reps)
        t = time.perf_counter()
        nb = naive_batch(tree, cubes)
        naive_batch_fps = len(cubes) / (time.perf_counter() - t)
        t = time.perf_counter()
        eb = exact_batch(tree, points, cubes)
        exact_batch_fps = len(cubes) / (time.perf_counter() - t)

        row = dict(
            scene=scene, points=len(points), frames=len(cubes),
            rust_frame_us=rust["cpu_frame_us_median"], rust_batch_fps=rust["cpu_batch_fps"],
            rust_index_ms=rust["index_build_ms"], scipy_tree_ms=build_ms,
            scipy_frame_us=naive_us, scipy_filtered_frame_us=exact_us,
            scipy_batch_fps=naive_batch_fps, scipy_filtered_batch_fps=exact_batch_fps,
            max_abs_diff=float(max(np.abs(x - ours).max() for x in (naive, exact, nb, eb))),
            filtered_vs_plain=float(np.abs(exact - naive).max()),
        )
        rows.append(row)
        print(json.dumps(row), flush=True)

    print()
    print(f"{'scene':<18} {'points':>8} | {'Rust µs/frame':>13} {'cKDTree µs':>10} {'ratio':>6} {'+filter µs':>10} | "
          f"{'Rust frames/s':>13} {'cKDTree f/s':>11} {'ratio':>6} | {'max|diff|':>9}")
    for r in rows:
        print(f"{r['scene']:<18} {r['points']:>8} | {r['rust_frame_us']:>13.1f} {r['scipy_frame_us']:>10.1f} "
              f"{r['scipy_frame_us'] / r['rust_frame_us']:>5.0f}× {r['scipy_filtered_frame_us']:>10.1f} | "
              f"{r['rust_batch_fps']:>13.0f} {r['scipy_batch_fps']:>11.0f} {r['rust_batch_fps'] / r['scipy_batch_fps']:>5.0f}× | "
              f"{r['max_abs_diff']:>9.1e}")
    worst = max(r["max_abs_diff"] for r in rows)
    print("\nper-frame speed-up over SciPy cKDTree (one thread each): "
          + ", ".join(f"{r['scene']} {r['scipy_frame_us'] / r['rust_frame_us']:.0f}×" for r in rows))
    print(f"values: max |SciPy − Rust| = {worst:.2e} m over all scenes, frames and both SciPy variants")
    if worst > 1e-5:
        sys.exit("SciPy and Rust disagree")


if __name__ == "__main__":
    main()
