"""Runs a recipe file (training/recipes/*.toml): the steps that made a shipped package, from the
data build to the exported, evaluated package with its card, by one command.

    cd training
    ../.venv/bin/python -m hmd2_training.recipe recipes/hmd2.toml            # models/hmd2, all of it
    ../.venv/bin/python -m hmd2_training.recipe recipes/hmd2.toml --dry-run  # print the commands only

Every path in a recipe is relative to the repository root (the steps run there).

A recipe is a list of ``[[step]]`` tables, each ``do`` (what runs) and ``args`` (one string,
split like a shell line after the placeholders are filled in):

- ``dataset`` / ``eval``: ``hmd2 dataset`` / ``hmd2 eval`` (the binary ``{hmd2}``);
- ``train``, ``ablate``, ``select``, ``export``, ``card``, ``unpack``: ``python -m hmd2_training.<do>``;
- ``copy``: ``args`` = files then a destination folder (created), like ``cp``.

Placeholders: ``{data}`` (the data builds, default ``data``), ``{runs}`` (the run folders,
default ``runs/<recipe name>``: a reproduction never writes over ``checkpoints/``), ``{models}``
(the packages, default ``{runs}/models``), ``{bandai}``, ``{hmd2}``, any key of the recipe's
``[vars]`` table, and ``{phase_start:RUN}``: the step at which the last training phase of run
folder RUN began (from ``RUN/phases.jsonl``), for selecting among that phase's snapshots.
``--set key=value`` overrides any of them. A step whose ``creates`` path exists is skipped, and
training steps resume from their run's ``ckpt.pt``, so an interrupted recipe continues where it
stopped when run again.

``--minutes-scale F`` multiplies every ``--max-minutes``/``--decay-from-minutes``,
``--max-steps-cap N`` caps every ``--max-steps`` and ``--dataset-args`` / ``--train-args`` add
arguments to every data build / training step (``--limit 24``, ``--device cuda``): the same
procedure at a tiny budget, for trying a recipe end to end. Budgets are minutes of training on the machine
named in the recipe; another machine reaches other step counts in the same minutes.
"""
import argparse
import json
import os
import pathlib
import re
import shlex
import subprocess
import sys
import tomllib

ROOT = pathlib.Path(__file__).resolve().parents[2]
PY_STEPS = {"train", "ablate", "select", "export", "card", "unpack"}


def load(path):
    r = tomllib.loads(pathlib.Path(path).read_text())
    for i, s in enumerate(r.get("step", [])):
        if s.get("do") not in PY_STEPS | {"dataset", "eval", "copy"}:
            raise ValueError(f"{path}: step {i + 1}: unknown do = {s.get('do')!r}")
    return r


def placeholders(recipe, overrides):
    v = {"data": "data", "bandai": "../shared/data/bandai-namco", "hmd2": "target/release/hmd2"}
    v["runs"] = overrides.get("runs", f"runs/{recipe['name']}")
    v["models"] = overrides.get("models", v["runs"] + "/models")
    v.update(recipe.get("vars", {}))
    v.update(overrides)
    return v


def phase_start(run) -> int:
    lines = (ROOT / run / "phases.jsonl").read_text().splitlines()
    return int(json.loads(lines[-1])["from_step"])


def fill(text, v, resolve_phases=True):
    """Fills ``{key}`` from ``v`` (values may hold placeholders), then ``{phase_start:RUN}``."""
    def one(m):
        if m.group(1) not in v:
            raise KeyError(f"no value for {{{m.group(1)}}} (use --set {m.group(1)}=…)")
        return str(v[m.group(1)])
    for _ in range(10):
        new = re.sub(r"\{([a-z_0-9]+)\}", one, text)
        if new == text:
            break
        text = new
    if resolve_phases:
        text = re.sub(r"\{phase_start:([^{}]+)\}", lambda m: str(phase_start(m.group(1))), text)
    return text


def scale_args(args, minutes_scale, steps_cap):
    out = list(args)
    for i, a in enumerate(out[:-1]):
        if a in ("--max-minutes", "--decay-from-minutes") and minutes_scale != 1.0:
            x = float(out[i + 1])
            out[i + 1] = repr(x * minutes_scale if x >= 0 else x)
        if a == "--max-steps" and steps_cap:
            out[i + 1] = str(min(int(out[i + 1]), steps_cap))
    return out


def command(step, v, minutes_scale=1.0, steps_cap=0, extra_train=(), resolve_phases=True, extra_dataset=()):
    args = shlex.split(fill(step.get("args", ""), v, resolve_phases))
    do = step["do"]
    if do in ("dataset", "eval"):
        return [fill("{hmd2}", v), do] + args + (list(extra_dataset) if do == "dataset" else [])
    if do == "copy":
        return ["copy"] + args
    if do == "train":
        args = scale_args(args, minutes_scale, steps_cap) + list(extra_train)
    return [sys.executable, "-m", f"hmd2_training.{do}"] + args


def run(path, overrides=None, dry_run=False, minutes_scale=1.0, steps_cap=0, extra_train=(), start=1,
        extra_dataset=()):
    recipe = load(path)
    v = placeholders(recipe, overrides or {})
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "training"), os.environ.get("PYTHONPATH", "")]))
    for i, step in enumerate(recipe["step"], 1):
        if i < start:
            continue
        creates = fill(step["creates"], v) if "creates" in step else None
        if creates and (ROOT / creates).exists():
            print(f"[{i}] {step['do']}: {creates} exists, skipped", flush=True)
            continue
        cmd = command(step, v, minutes_scale, steps_cap, extra_train, not dry_run, extra_dataset)
        print(f"[{i}] {shlex.join(cmd)}", flush=True)
        if dry_run:
            continue
        if cmd[0] == "copy":
            dst = ROOT / cmd[-1]
            dst.mkdir(parents=True, exist_ok=True)
            for f in cmd[1:-1]:
                (dst / pathlib.Path(f).name).write_bytes((ROOT / f).read_bytes())
            continue
        subprocess.run(cmd, cwd=ROOT, env=env, check=True)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("recipe")
    p.add_argument("--dry-run", action="store_true", help="print the commands, run nothing")
    p.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE", help="override a placeholder")
    p.add_argument("--minutes-scale", type=float, default=1.0)
    p.add_argument("--max-steps-cap", type=int, default=0)
    p.add_argument("--from", dest="start", type=int, default=1, help="start at step N (1-based)")
    p.add_argument("--train-args", default="", help="more arguments for every training step (e.g. '--device cuda')")
    p.add_argument("--dataset-args", default="", help="more arguments for every data build (e.g. '--limit 24')")
    a = p.parse_args()
    overrides = dict(kv.split("=", 1) for kv in a.set)
    run(a.recipe, overrides, a.dry_run, a.minutes_scale, a.max_steps_cap, shlex.split(a.train_args), a.start,
        shlex.split(a.dataset_args))


if __name__ == "__main__":
    main()
