"""Model cards: the split the package trained on reaches the card (export.py records it from split.json), and
regenerating a card keeps its hand-written Recipe and Notes sections."""
import json

from hmd2_training.card import split_text
from hmd2_training.export import training_split


def test_the_split_beside_the_tensors_reaches_the_card(tmp_path):
    (tmp_path / "tensors").mkdir()
    (tmp_path / "split.json").write_text(json.dumps({
        "version": "v2", "val_styles": ["dataset-2_youthful", "dataset-2_exhausted"],
        "test_styles": ["dataset-2_elderly", "dataset-1_old"], "train": [], "val": [], "test": []}))
    recorded = training_split(tmp_path / "tensors")
    assert recorded["split"]["version"] == "v2"
    text = split_text({"training": {"config": {}, **recorded}})
    assert text.startswith("v2:") and "val: youthful, exhausted;" in text and "test: elderly, old)" in text


def test_without_a_split_file_nothing_is_recorded_and_the_card_says_v1(tmp_path):
    assert training_split(tmp_path / "tensors") == {}
    assert split_text({"training": {"config": {}}}).startswith("v1:")


def _package(tmp_path, kind="regressor"):
    """A package folder with just what card.write reads, and a run with a two-line log."""
    pkg, run = tmp_path / "models" / "tiny", tmp_path / "run"
    pkg.mkdir(parents=True)
    run.mkdir()
    cfg = {"kind": kind, "data": "../data/bandai-v2/tensors", "lr": 2e-4, "max_minutes": 10.0, "batch": 32,
           "decay_from_minutes": 5.0, "mirror": 0.5, "ema": 0.999,
           "model": {"width": 128, "layers": 4, "heads": 4}}
    (pkg / "manifest.json").write_text(json.dumps({
        "name": "tiny", "kind": kind, "window": 120, "fps": 60,
        "skeleton": {"names": ["Hips", "Spine", "Chest", "Neck", "Head", "Shoulder_L", "Arm_L"]},
        "conditions": {"pc": False, "image": False}, "golden": {"tolerance": 1e-4},
        "training": {"config": cfg}}))
    (run / "log.jsonl").write_text(json.dumps({"step": 100, "loss": 0.5, "minutes": 1.0}) + "\n"
                                   + json.dumps({"step": 200, "loss": 0.25, "minutes": 2.0, "val_loss": 0.4}) + "\n")
    return pkg, run


def _titles(text):
    return [l[3:] for l in text.splitlines() if l.startswith("## ")]


def test_regenerating_a_card_keeps_its_hand_written_recipe_and_notes(tmp_path):
    from hmd2_training.card import write
    pkg, run = _package(tmp_path)
    write(pkg, run, None, "a test machine", notes="Note line one.\n\nNote line two.",
          recipe="1. From scratch.\n2. Fine-tuned.")
    first = (pkg / "MODEL_CARD.md").read_text()
    assert _titles(first) == ["Data", "Recipe", "Training", "How to use", "Notes", "Files"]
    # Regenerated without --recipe/--notes (e.g. after a new evaluation): both sections survive
    # unchanged, and the generated sections are rebuilt from the manifest and log.
    write(pkg, run, None, "another machine")
    second = (pkg / "MODEL_CARD.md").read_text()
    assert "1. From scratch.\n2. Fine-tuned." in second and "Note line one.\n\nNote line two." in second
    assert "another machine" in second and "a test machine" not in second
    assert _titles(second) == _titles(first)
    assert "200 steps of batch 32" in second and "session" not in second.lower()


def test_an_explicit_recipe_replaces_the_old_one_and_empty_removes_notes(tmp_path):
    from hmd2_training.card import write
    pkg, run = _package(tmp_path)
    write(pkg, run, None, "m", notes="old notes", recipe="old recipe")
    write(pkg, run, None, "m", notes="", recipe="new recipe")
    text = (pkg / "MODEL_CARD.md").read_text()
    assert "new recipe" in text and "old recipe" not in text
    assert "Notes" not in _titles(text) and "old notes" not in text
