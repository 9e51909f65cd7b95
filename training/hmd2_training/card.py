"""Writes a package's MODEL_CARD.md from its manifest, its training log and the evaluation report
(`hmd2 eval` report.json), so the card quotes measured numbers only.

    python -m hmd2_training.card --package ../models/hmd2 --run ../checkpoints/v2/hmd2_l1 \
        --report ../docs/results/v2/test-session15/report.json --machine "2-core AMD EPYC KVM guest"

The card's sections: the model, Data (training data, split, license), Recipe, Training (the run's
last command, steps, time, losses), Test-split metrics, int8, How to use, Notes, Files. Everything
is generated except **Recipe** (how the weights were made: the lineage of the run and which
checkpoint was exported) and **Notes**, which are written by hand: `--recipe` / `--notes` set them,
and when they are not given the card being replaced keeps its own.
"""
import argparse
import json
import pathlib

METRICS = [("mpjpe_cm", "MPJPE (cm)"), ("hand_pe_cm", "Hand PE (cm)"), ("upper_pe_cm", "Upper PE (cm)"),
           ("lower_pe_cm", "Lower PE (cm)"), ("top5_mpjpe_cm", "Top-5 % MPJPE (cm)"), ("fid", "FID"),
           ("diversity", "Diversity"), ("foot_sliding", "Foot sliding (cm/s)"), ("floor_pen_cm", "Floor penetration (cm)"),
           ("ms_per_frame", "Runtime (ms per frame, eval settings)")]


def fmt(v):
    # A std of float round-off (deterministic sampling, τ = 0) is no spread: the rule of report.md
    # (crates/hmd2-eval/src/report.rs, `cell`).
    return f"{v['mean']:.3g} ± {v['std']:.2g}" if v.get("std", 0) > 1e-5 * abs(v["mean"]) else f"{v['mean']:.3g}"


def split_text(manifest):
    """Which styles validation and test hold out, from the manifest (export.py records the split's
    ``split.json``); packages exported before it was recorded trained on v1."""
    sp = manifest["training"].get("split") or {
        "version": "v1", "val_styles": ["youthful", "childish", "happy"], "test_styles": ["elderly", "old", "tired"]}
    short = lambda styles: ", ".join(x.split("_", 1)[-1] for x in styles)
    return (f"{sp['version']}: validation and test hold out whole styles (val: {short(sp['val_styles'])}; "
            f"test: {short(sp['test_styles'])})")


HAND_WRITTEN = ("Recipe", "Notes")


def hand_written_sections(card_text):
    """The bodies of the hand-written sections (``## Recipe``, ``## Notes``) of an existing card,
    by title, without surrounding blank lines; other sections are regenerated."""
    found, title, body = {}, None, []
    for line in card_text.splitlines() + ["## "]:
        if line.startswith("## "):
            if title in HAND_WRITTEN:
                found[title] = "\n".join(body).strip("\n")
            title, body = line[3:].strip(), []
        elif title is not None:
            body.append(line)
    return {k: v for k, v in found.items() if v.strip()}


def usage_lines(m, package):
    """How to run the package, by kind."""
    where = f"models/{package.name}"
    if m["kind"] == "motion_encoder":
        return ["The feature space of FID and Diversity: `hmd2 eval` reads it (`--motion-encoder "
                f"{where}`, the default); in Rust it opens through `hmd2_infer::package`.", ""]
    return ["```bash",
            f"hmd2 infer --sequence ../shared/data/aria-mps-sample --model {where} --out body.glb   # .bvh, .npz",
            f"hmd2 eval --sequences data/bandai-v2 --model {where} --report out/",
            f"hmd2-viewer ../shared/data/aria-mps-sample --model {where}",
            "```", "",
            f"In Rust: `hmd2_infer::package::ModelPackage::open(\"{where}\")`, then `hmd2_infer::Engine` with the "
            "offline sampler or the streaming tracker (crates/hmd2-infer/README.md). The package's settings "
            "(the manifest's `defaults`) apply unless a command overrides them.", ""]


def write(package, run, report, machine, notes=None, report_name=None, recipe=None):
    """Writes ``package/MODEL_CARD.md``. ``notes`` and ``recipe`` of None keep the existing card's
    sections of those names (an empty string removes them)."""
    package, run = pathlib.Path(package), pathlib.Path(run)
    card_path = package / "MODEL_CARD.md"
    kept = hand_written_sections(card_path.read_text()) if card_path.exists() else {}
    notes = kept.get("Notes", "") if notes is None else notes
    recipe = kept.get("Recipe", "") if recipe is None else recipe
    m = json.loads((package / "manifest.json").read_text())
    log = [json.loads(l) for l in (run / "log.jsonl").read_text().splitlines() if l.strip()]
    last = log[-1] if log else {}
    vals = [r for r in log if "val_loss" in r]
    cfg = m["training"]["config"]
    mc = cfg["model"]
    extra = cfg.get("extra_data") or []
    extra = [extra] if isinstance(extra, str) else extra  # older configs hold one folder as a string
    lines = [f"# {m['name']}", "",
             f"Kind: **{m['kind']}**. Skeleton: {len(m['skeleton']['names'])} joints "
             f"({', '.join(m['skeleton']['names'][:6])}, …). Window T = {m['window']} frames at {m['fps']} Hz. "
             f"Conditions: PC = {m['conditions']['pc']}, image = {m['conditions']['image']}.", ""]
    if m["kind"] == "diffusion":
        lines += [f"Denoiser: width {mc['width']}, {mc['layers']} layers, {mc['heads']} heads, adaLN-Zero timestep "
                  f"conditioning, x0 prediction; cosine schedule N = {m['schedule']['train_steps']}; default DDIM "
                  f"S = {m['defaults']['steps']}, η = {m['defaults']['eta']}, initial-noise scale τ = "
                  f"{m['defaults'].get('temperature', 1.0):g}."
                  + (f" PC condition dropped with p = {cfg['cond_drop_pc']} in training (classifier-free guidance "
                     "possible)." if m["conditions"]["pc"] else " No PC condition (the paper's ablation)."), ""]
    lines += ["## Data", "",
              "Training split of `hmd2 dataset` on the Bandai-Namco Research Motion Datasets 1 and 2 (real mocap, "
              f"synthetic Aria-style head trajectories and SLAM points; see docs/dataset.md), split {split_text(m)}. "
              "License: the data is CC BY-NC 4.0, so this model is for non-commercial use.", ""]
    if recipe:
        lines += ["## Recipe", "", recipe, ""]
    lines += ["## Training", "",
              f"`python -m hmd2_training.train --kind {cfg['kind']} --data {cfg.get('data', '../data/bandai/tensors')} --out {run} "
              f"--width {mc['width']} --layers {mc['layers']} --heads {mc['heads']} --lr {cfg['lr']} "
              f"--max-minutes {cfg['max_minutes']:g}"
              + (f" --decay-from-minutes {cfg['decay_from_minutes']:g}" if cfg.get("decay_from_minutes", -1) >= 0 else "")
              + (f" --position-loss {cfg['position_loss']:g}" if cfg.get("position_loss") else "")
              + (f" --t-focus {cfg['t_focus']:g} --t-focus-from {cfg['t_focus_from']}" if cfg.get("t_focus") else "")
              + (" --l1-loss 1" if cfg.get("l1_loss") else "")
              + (f" --pc-noise {cfg['pc_noise']:g}" if cfg.get("pc_noise") else "")
              + (f" --mirror {cfg['mirror']:g}" if cfg.get("mirror") else "")
              + (f" --ema {cfg['ema']:g}" if cfg.get("ema") else "")
              + (f" --extra-data {' '.join(extra)} --extra-fraction {cfg['extra_fraction']:g}"
                 if extra and cfg.get("extra_fraction") else "")
              + "` (the run's last phase; it resumes from `ckpt.pt`, and `--max-minutes` counts the time already "
              "spent)  ",
              f"{last.get('step', 0)} steps of batch {cfg['batch']} in {last.get('minutes', 0):.1f} min on {machine}, "
              f"one thread. Final train loss {last.get('loss', float('nan')):.4g}"
              + (f", last validation loss {vals[-1]['val_loss']:.4g} (step {vals[-1]['step']})." if vals else "."),
              "", "This is a **short CPU run**: the model is far from converged; expect the numbers below to improve "
              "with a longer run (the training resumes from `ckpt.pt`).", ""]
    if report:
        r = json.loads(pathlib.Path(report).read_text())
        mine = [x for x in r["models"] if x["name"] == (report_name or m["name"])]
        if mine:
            x = mine[0]
            lines += ["## Test-split metrics", "",
                      f"`{r['command']}`  ", f"Machine: {r['machine']}. K = {x['samples']} samples, h = {x['latency']}, "
                      f"S = {x['steps']}" + (f", τ = {x.get('temperature', 1.0):g}" if x["kind"] == "diffusion" else "")
                      + "; ± is the std over samples.", "",
                      "| metric | value |", "|---|---|"]
            lines += [f"| {name} | {fmt(x['overall'][k])} |" for k, name in METRICS if k in x["overall"]]
            lines.append("")
    if m.get("int8"):
        lines += ["## int8", "", f"`denoiser_int8.onnx`: {m['int8']['method']}; relative RMS of x0 vs fp32 on the "
                  f"golden input: {m['int8']['vs_fp32_golden']['x0_relative_rms']:.3%}.", ""]
    lines += ["## How to use", ""] + usage_lines(m, package)
    if notes:
        lines += ["## Notes", "", notes, ""]
    lines += ["## Files", "", "`manifest.json` (skeleton, shapes, normalisation baked into the graphs, schedule, "
              "defaults), the ONNX graphs, `golden/` (PyTorch input → output pairs; tolerance "
              f"{m['golden']['tolerance']})."]
    card_path.write_text("\n".join(lines) + "\n")


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--package", required=True)
    p.add_argument("--run", required=True)
    p.add_argument("--report")
    p.add_argument("--machine", default="2-core Intel Xeon KVM guest")
    p.add_argument("--notes", help="the Notes section (default: keep the existing card's; '' removes it)")
    p.add_argument("--recipe", help="the Recipe section (default: keep the existing card's; '' removes it)")
    p.add_argument("--report-name", help="the model's name in the report, when it was evaluated under another name")
    a = p.parse_args()
    write(a.package, a.run, a.report, a.machine, a.notes, a.report_name, a.recipe)


if __name__ == "__main__":
    main()
