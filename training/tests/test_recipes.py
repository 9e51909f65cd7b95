"""The recipe files: each parses, fills every placeholder, passes the trainer's own argument
parser, chains its phases (a run folder's budgets only grow), and ends with the package it
reproduces exported and carded."""
import pathlib
import shlex

import pytest

from hmd2_training import recipe as R
from hmd2_training.train import parser as train_parser

RECIPES = sorted((pathlib.Path(__file__).resolve().parents[1] / "recipes").glob("*.toml"))
SHIPPED = {"hmd2", "hmd2-no-pc", "head-regressor", "head-regressor-fk", "motion-encoder"}


def test_every_shipped_package_has_a_recipe():
    assert {p.stem for p in RECIPES} == SHIPPED
    models = pathlib.Path(__file__).resolve().parents[2] / "models"
    assert SHIPPED <= {p.name for p in models.iterdir() if (p / "MODEL_CARD.md").exists()}
    for name in SHIPPED:  # each card states the command that reproduces it
        assert f"-m hmd2_training.recipe recipes/{name}.toml" in (models / name / "MODEL_CARD.md").read_text()


@pytest.mark.parametrize("path", RECIPES, ids=lambda p: p.stem)
def test_recipe_steps_are_valid_commands(path):
    r = R.load(path)
    v = R.placeholders(r, {})
    budgets = {}
    for step in r["step"]:
        cmd = R.command(step, v, resolve_phases=False)
        text = shlex.join(cmd)
        assert "{" not in text.replace("{phase_start:", ""), text  # every placeholder filled
        if step["do"] == "train":
            a = train_parser().parse_args(cmd[3:])
            key = a.out
            assert a.max_minutes >= budgets.get(key, 0), f"{key}: budget goes down"
            budgets[key] = a.max_minutes
            assert a.out.startswith(v["runs"])  # never over checkpoints/
    dos = [s["do"] for s in r["step"]]
    assert dos[-1] == "card" and "export" in dos
    export = shlex.split(R.fill(r["step"][dos.index("export")]["args"], v))
    assert export[export.index("--out") + 1] == f"{v['models']}/{path.stem}"


def test_phase_start_reads_the_last_phase(tmp_path, monkeypatch):
    monkeypatch.setattr(R, "ROOT", tmp_path)
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "phases.jsonl").write_text('{"from_step": 0}\n{"from_step": 1234}\n')
    assert R.fill("--from-step {phase_start:{where}/run}", {"where": "."}) == "--from-step 1234"
    with pytest.raises(KeyError):
        R.fill("{nope}", {})
    assert R.scale_args(["--max-minutes", "60", "--decay-from-minutes", "-1", "--max-steps", "900"], 0.5, 7) == \
        ["--max-minutes", "30.0", "--decay-from-minutes", "-1.0", "--max-steps", "7"]
