"""The model card names the split the package trained on (export.py records it from split.json)."""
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
