"""Model selection on the validation split: exports a run's snapshots (``--snapshot-every``) and
averages of its last few (stochastic weight averaging), evaluates each with
``hmd2 eval --subset val``, and writes the best weights by validation MPJPE to ``<run>/model.pt``,
with the whole table in ``<run>/selection.json``. The test split is never looked at.

    python -m hmd2_training.select --run ../checkpoints/hmd2 --pc-ae ../checkpoints/pc_ae \
        --sequences ../data/bandai --limit 1000 --every 2 --average 4 8

``--limit`` takes the first N validation sequences by name (all of dataset-1 for small N): select on
the whole split (``--limit 1000``). ``--from-step`` keeps one training phase's snapshots and
``--extra name=path`` adds other weights (e.g. the previous selection) to the same comparison.
``--style S`` scores only the validation sequences of one style label (e.g. a held-out style that
resembles the test's; ``hmd2 eval --style``). ``--also-sequences DIR`` adds another build's validation split (e.g. the stooped build of
``hmd2 dataset --stoop-max-deg``); the criterion is then the mean MPJPE over all the sets.
"""
import argparse
import json
import pathlib
import shutil
import subprocess
import tempfile

import torch

from .export import export

ROOT = pathlib.Path(__file__).resolve().parents[2]


def average(paths):
    """Element-wise mean of several state dicts of the same model."""
    dicts = [torch.load(p) for p in paths]
    return {k: sum(d[k].float() for d in dicts) / len(dicts) for k in dicts[0]}


def candidates(snapshots, every: int, averages):
    out = {f"step{p.stem}": [p] for p in snapshots[::-1][::every]}
    out.update({f"avg{n}-to{snapshots[-1].stem}": snapshots[-n:] for n in averages if 1 < n <= len(snapshots)})
    return out


def select(run, pc_ae, sequences, limit, every, averages, steps, samples, hmd2, from_step=0, extra=(), temperature=1.0,
           also=(), style=None):
    run = pathlib.Path(run)
    snapshots = sorted((p for p in (run / "snapshots").glob("*.pt") if int(p.stem) > from_step), key=lambda p: int(p.stem))
    if not snapshots:
        raise SystemExit(f"{run}/snapshots has no snapshots after step {from_step} (train with --snapshot-every N)")
    cands = candidates(snapshots, every, averages)
    for e in extra:
        name, _, path = e.partition("=")
        cands[name] = [pathlib.Path(path)]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        models = []
        for name, paths in cands.items():
            r = tmp / "runs" / name
            r.mkdir(parents=True)
            for f in ("config.json", "stats.npz"):
                shutil.copy(run / f, r / f)
            torch.save(average(paths), r / "model.pt")
            export(r, tmp / name, pc_ae, pathlib.Path(sequences) / "tensors" / "train" / "skeleton.json",
                   name=name, steps=steps, temperature=temperature)
            models += ["--model", str(tmp / name)]
        per_set = {}
        for i, seqs in enumerate([sequences, *also]):
            subprocess.run([hmd2, "eval", "--sequences", str(seqs), "--subset", "val", "--limit", str(limit),
                            "--samples", str(samples), "--motion-encoder", str(ROOT / "models" / "motion-encoder"),
                            *(["--style", style] if style else []),
                            "--report", str(tmp / f"report{i}"), *models], check=True)
            report = json.loads((tmp / f"report{i}" / "report.json").read_text())
            # FID is absent when the set is too small for it (a tiny try): NaN, not a failure.
            per_set[str(seqs)] = {m["name"]: {k: m["overall"].get(k, {}).get("mean", float("nan"))
                                              for k in ("mpjpe_cm", "lower_pe_cm", "hand_pe_cm", "fid")}
                                  for m in report["models"] if m["name"] in cands}  # not eval's baselines
    sets = list(per_set.values())
    rows = {n: {k: sum(s[n][k] for s in sets) / len(sets) for k in sets[0][n]} for n in sets[0]}
    best = min(rows, key=lambda n: rows[n]["mpjpe_cm"])
    torch.save(average(cands[best]), run / "model.pt")
    result = {"criterion": "validation MPJPE" + (f" of the style {style}" if style else "")
              + (f", mean over {len(sets)} builds" if len(sets) > 1 else ""),
              "subset": "val", "style": style, "limit": limit, "samples": samples, "steps": steps,
              "temperature": temperature,
              "from_step": from_step,
              "chosen": best, "snapshots": [p.name for p in cands[best]], "candidates": rows}
    if len(sets) > 1:
        result["per_build"] = per_set
    (run / "selection.json").write_text(json.dumps(result, indent=2))
    for n, v in sorted(rows.items(), key=lambda kv: kv[1]["mpjpe_cm"]):
        each = "  ".join(f"{s[n]['mpjpe_cm']:.2f}/{s[n]['lower_pe_cm']:.2f}" for s in sets) if len(sets) > 1 else ""
        print(f"{n:>20}  MPJPE {v['mpjpe_cm']:.2f}  Lower {v['lower_pe_cm']:.2f}  Hand {v['hand_pe_cm']:.2f}  FID {v['fid']:.3f}  {each}")
    print(f"chose {best}: {run / 'model.pt'}")
    return result


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--run", required=True)
    p.add_argument("--pc-ae", help="run folder of the PC autoencoder (diffusion with PC)")
    p.add_argument("--sequences", default=str(ROOT / "data" / "bandai"))
    p.add_argument("--limit", type=int, default=100, help="first N validation sequences")
    p.add_argument("--every", type=int, default=1, help="evaluate every k-th snapshot, newest first")
    p.add_argument("--average", type=int, nargs="*", default=[], help="also the mean weights of the last N snapshots")
    p.add_argument("--steps", type=int, default=2, help="DDIM steps of the packages (the shipped default)")
    p.add_argument("--temperature", type=float, default=1.0, help="initial-noise scale of the packages (the shipped default)")
    p.add_argument("--samples", type=int, default=2)
    p.add_argument("--hmd2", default=str(ROOT / "target" / "release" / "hmd2"))
    p.add_argument("--from-step", type=int, default=0, help="only snapshots after this step (a new training phase)")
    p.add_argument("--extra", nargs="*", default=[], metavar="NAME=PATH",
                   help="more candidate weights, e.g. the previously selected model.pt")
    p.add_argument("--also-sequences", nargs="*", default=[], metavar="DIR",
                   help="more builds whose validation split joins the criterion (mean MPJPE over the builds)")
    p.add_argument("--style", help="score only the validation sequences of this style label")
    a = p.parse_args()
    select(a.run, a.pc_ae, a.sequences, a.limit, a.every, a.average, a.steps, a.samples, a.hmd2, a.from_step, a.extra,
           a.temperature, a.also_sequences, a.style)


if __name__ == "__main__":
    main()
