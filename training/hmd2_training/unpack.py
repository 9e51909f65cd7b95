"""Recover a run's ``model.pt`` from a shipped diffusion package, so checkpoints/ need not hold a
second copy of weights that ``models/<name>/torch_denoiser.pt`` already has.

``export.py`` saves ``DenoiserGraph(m, stats).state_dict()``: the denoiser's parameters under
``m.`` plus the normalisation buffers (``head_mean``, ``head_std``, ``pc_mean``, ``pc_std``). The
denoiser's own state dict — what ``train.py`` writes as ``model.pt`` and what ``select.py``,
``export.py`` and ``ablate.py`` load — is the ``m.`` part with the prefix removed.

    python -m hmd2_training.unpack --package ../models/hmd2 --out ../checkpoints/v2/hmd2_l1
"""
import argparse
import json
import pathlib

import torch

from .config import ModelConfig
from .model import Denoiser


def model_config(manifest: dict) -> ModelConfig:
    """The ModelConfig the package was trained with (recorded by export.py in the manifest)."""
    return ModelConfig(**manifest["training"]["config"]["model"])


def denoiser_state(package: pathlib.Path) -> dict:
    """The denoiser's state dict, exactly as train.py saved it, from a package's torch_denoiser.pt."""
    manifest = json.loads((package / "manifest.json").read_text())
    if manifest.get("kind") != "diffusion":
        raise ValueError(f"{package}: kind {manifest.get('kind')!r} holds no PyTorch denoiser")
    name = manifest.get("torch", {}).get("denoiser", "torch_denoiser.pt")
    graph_state = torch.load(package / name, map_location="cpu", weights_only=True)
    state = {k[len("m."):]: v for k, v in graph_state.items() if k.startswith("m.")}
    # Strict load: a missing or unexpected key is an error here, not a silent partial model.
    Denoiser(model_config(manifest)).load_state_dict(state, strict=True)
    return state


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--package", required=True, type=pathlib.Path)
    ap.add_argument("--out", required=True, type=pathlib.Path, help="run folder; model.pt is written there")
    ap.add_argument("--force", action="store_true", help="replace an existing model.pt")
    a = ap.parse_args()
    target = a.out / "model.pt"
    if target.exists() and not a.force:
        raise SystemExit(f"{target}: exists; pass --force to replace it")
    a.out.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(".model.pt.tmp")
    torch.save(denoiser_state(a.package), tmp)
    tmp.replace(target)
    print(f"wrote {target}")


if __name__ == "__main__":
    main()
