"""export.py's engine-side extras: the int8 denoiser (quantize_dynamic) and the PyTorch weights
that the engine's bench runs in eager mode."""
import json
import subprocess
import sys

import numpy as np
import pytest

torch = pytest.importorskip("torch")
ort = pytest.importorskip("onnxruntime")
pytest.importorskip("onnxruntime.quantization")

from hmd2_training.tiny import make


def test_int8_graph_and_torch_weights(tmp_path):
    m = make(tmp_path, "diffusion", window=16)
    assert m["graphs"]["denoiser_int8"]["inputs"] == m["graphs"]["denoiser"]["inputs"]
    assert (tmp_path / "denoiser_int8.onnx").exists()
    assert m["int8"]["vs_fp32_golden"]["x0_relative_rms"] < 0.05
    assert (tmp_path / m["torch"]["denoiser"]).exists()
    out = subprocess.run([sys.executable, "-m", "hmd2_training.bench_torch", "--package", str(tmp_path),
                          "--repeats", "3"], capture_output=True, text=True, check=True)
    r = json.loads(out.stdout)
    assert r["denoiser"]["median_ms"] > 0 and r["window_ms"]["median_ms"] > 0 and r["steps"] == 4
