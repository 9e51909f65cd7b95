"""Exports a trained run as an hmd2 model package: ONNX graphs + manifest.json + golden pairs.

    python -m hmd2_training.export --run runs/hmd2 --pc-ae runs/pc_ae --out models/hmd2-bandai

The graphs take **raw** engine features: the normalisation statistics of the training split are
baked into the graph (and listed in the manifest for reference), so the engine cannot apply them
twice or forget them. Golden pairs (inputs → PyTorch outputs, .npy) let the engine prove it
runs the same computation within ``tolerance``.
"""
import argparse
import json
import pathlib

import numpy as np
import torch
from torch import nn

from . import diffusion as D
from .config import DiffusionConfig, ModelConfig, TrainConfig
from .data import Split
from .model import Denoiser, HeadOnlyRegressor, MotionAutoencoder, MotionEncoder, PCAutoencoder, PCEncoder

PACKAGE_FORMAT_VERSION = 1
OPSET = 17


class DenoiserGraph(nn.Module):
    """x_t, t, head (raw), [pc (raw), pc_keep] → x0; normalisation inside."""

    def __init__(self, m: Denoiser, stats):
        super().__init__()
        self.m = m
        self.register_buffer("head_mean", torch.tensor(stats["head_mean"]))
        self.register_buffer("head_std", torch.tensor(stats["head_std"]))
        self.has_pc = m.cfg.pc_dim > 0
        if self.has_pc:
            self.register_buffer("pc_mean", torch.tensor(stats["pc_mean"]))
            self.register_buffer("pc_std", torch.tensor(stats["pc_std"]))

    def forward(self, x_t, t, head, pc=None, pc_keep=None):
        B, T = x_t.shape[:2]
        h = (head - self.head_mean) / self.head_std
        if self.has_pc:
            p = (pc - self.pc_mean) / self.pc_std
        else:
            p, pc_keep = x_t.new_zeros(B, T, 0), x_t.new_zeros(B)
        return self.m(x_t, t, h, p, pc_keep, x_t.new_zeros(B, T, 0), x_t.new_zeros(B))


class RegressorGraph(nn.Module):
    def __init__(self, m: HeadOnlyRegressor, stats):
        super().__init__()
        self.m = m
        self.register_buffer("head_mean", torch.tensor(stats["head_mean"]))
        self.register_buffer("head_std", torch.tensor(stats["head_std"]))

    def forward(self, head):
        return self.m((head - self.head_mean) / self.head_std)


def io_spec(names, shapes):
    return [{"name": n, "shape": s, "dtype": "float32"} for n, s in zip(names, shapes)]


def load_run(run: pathlib.Path):
    raw = json.loads((run / "config.json").read_text())
    cfg = TrainConfig(**{k: v for k, v in raw.items() if k not in ("model", "diffusion")},
                      model=ModelConfig(**raw["model"]), diffusion=DiffusionConfig(**raw["diffusion"]))
    stats = dict(np.load(run / "stats.npz")) if (run / "stats.npz").exists() else {}
    return cfg, stats


def export_onnx(module, args, path, input_names, output_names, dynamic_batch):
    axes = {n: {0: "batch"} for n in input_names + output_names} if dynamic_batch else None
    torch.onnx.export(module, args, str(path), input_names=input_names, output_names=output_names,
                      opset_version=OPSET, dynamic_axes=axes, dynamo=False)


INT8_METHOD = "onnxruntime.quantization.quantize_dynamic(QInt8, reduce_range=True)"


def quantize_int8(src, dst):
    """ONNX Runtime dynamic quantisation (int8 weights, DynamicQuantizeMatMul; docs/design.md §7).
    ``reduce_range`` (7-bit weights): on x86 CPUs without VNNI (AVX2 only) ONNX Runtime's u8·s8
    kernels saturate their 16-bit pair sums with full-range weights (measured: relative RMS 0.28
    instead of 0.01 on an AMD EPYC), which onnxruntime's quantisation docs warn about.
    Returns False when onnxruntime's quantisation tools are not installed."""
    try:
        from onnxruntime.quantization import QuantType, quantize_dynamic
    except ImportError:
        return False
    quantize_dynamic(str(src), str(dst), weight_type=QuantType.QInt8, reduce_range=True)
    return True


def int8_relative_rms(path, feeds, reference):
    """Relative RMS error of the int8 graph's output against the fp32 PyTorch reference."""
    import onnxruntime as ort
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    y = ort.InferenceSession(str(path), so).run(None, feeds)[0]
    return float(np.sqrt(np.mean((y - reference) ** 2)) / max(np.sqrt(np.mean(reference ** 2)), 1e-12))


def training_split(data):
    """The held-out styles of the split the run trained on (``split.json`` beside its tensors), so
    the model card names them; ``{}`` when the dataset is not at hand."""
    path = pathlib.Path(data).parent / "split.json"
    if not path.is_file():
        return {}
    s = json.loads(path.read_text())
    return {"split": {"version": s.get("version", "v1"), "val_styles": s["val_styles"], "test_styles": s["test_styles"]}}


def export(run, out, pc_ae_run=None, skeleton_json=None, name=None, seed=0, steps=None, guidance=1.0, temperature=1.0):
    run, out = pathlib.Path(run), pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "golden").mkdir(exist_ok=True)
    cfg, stats = load_run(run)
    mc = cfg.model
    g = torch.Generator().manual_seed(seed)
    T, Fm = mc.window, mc.motion_dim
    skeleton = json.loads(pathlib.Path(skeleton_json).read_text()) if skeleton_json else None
    graphs = {}
    golden = {}
    torch_files = {}
    int8_accuracy = {}

    def save(name_, arr):
        np.save(out / "golden" / f"{name_}.npy", np.ascontiguousarray(arr, dtype=np.float32))
        golden[name_] = f"golden/{name_}.npy"

    if cfg.kind == "motion_autoencoder":
        ae = MotionAutoencoder(Fm, T)
        ae.load_state_dict(torch.load(run / "model.pt"))
        enc = MotionEncoder(ae).eval()
        motion = torch.randn(2, T, Fm, generator=g) * 0.5
        export_onnx(enc, (motion,), out / "motion_encoder.onnx", ["motion"], ["feature"], True)
        graphs["motion_encoder"] = {"file": "motion_encoder.onnx", "inputs": io_spec(["motion"], [[-1, T, Fm]]),
                                    "outputs": io_spec(["feature"], [[-1, ae.to_latent.out_features]])}
        with torch.no_grad():
            save("motion", motion.numpy()), save("motion_feature", enc(motion).numpy())
        head = None
    else:
        head = torch.randn(1, T, mc.head_dim, generator=g) * torch.tensor(stats["head_std"]) + torch.tensor(stats["head_mean"])
        save("head", head.numpy())
    if cfg.kind == "motion_autoencoder":
        pass
    elif cfg.kind == "regressor":
        m = HeadOnlyRegressor(mc)
        m.load_state_dict(torch.load(run / "model.pt"))
        graph = RegressorGraph(m, stats).eval()
        export_onnx(graph, (head,), out / "regressor.onnx", ["head"], ["motion"], True)
        graphs["regressor"] = {"file": "regressor.onnx", "inputs": io_spec(["head"], [[-1, T, mc.head_dim]]),
                               "outputs": io_spec(["motion"], [[-1, T, Fm]])}
        with torch.no_grad():
            save("regressor_motion", graph(head).numpy())
    else:
        m = Denoiser(mc)
        m.load_state_dict(torch.load(run / "model.pt"))
        graph = DenoiserGraph(m, stats).eval()
        x_t = torch.randn(1, T, Fm, generator=g)
        t = torch.tensor([400.0])
        names = ["x_t", "t", "head"]
        shapes = [[-1, T, Fm], [-1], [-1, T, mc.head_dim]]
        args = [x_t, t, head]
        save("x_t", x_t.numpy()), save("t", t.numpy())
        if mc.pc_dim:
            ae = PCAutoencoder(mc.pc_dim)
            ae.load_state_dict(torch.load(pathlib.Path(pc_ae_run) / "model.pt"))
            enc = PCEncoder(ae).eval()
            vox = torch.rand(4, 10, 10, 10, generator=g) * 0.1
            export_onnx(enc, (vox,), out / "pc_encoder.onnx", ["voxels"], ["pc_feature"], True)
            graphs["pc_encoder"] = {"file": "pc_encoder.onnx", "inputs": io_spec(["voxels"], [[-1, 10, 10, 10]]),
                                    "outputs": io_spec(["pc_feature"], [[-1, mc.pc_dim]])}
            with torch.no_grad():
                save("voxels", vox.numpy()), save("pc_feature_of_voxels", enc(vox).numpy())
            pc = torch.randn(1, T, mc.pc_dim, generator=g) * torch.tensor(stats["pc_std"]) + torch.tensor(stats["pc_mean"])
            keep = torch.ones(1)
            names += ["pc", "pc_keep"]
            shapes += [[-1, T, mc.pc_dim], [-1]]
            args += [pc, keep]
            save("pc", pc.numpy()), save("pc_keep", keep.numpy())
        export_onnx(graph, tuple(args), out / "denoiser.onnx", names, ["x0"], True)
        graphs["denoiser"] = {"file": "denoiser.onnx", "inputs": io_spec(names, shapes), "outputs": io_spec(["x0"], [[-1, T, Fm]])}
        # The PyTorch weights too, so the engine's bench can run the same model in PyTorch eager.
        torch.save(graph.state_dict(), out / "torch_denoiser.pt")
        torch_files["denoiser"] = "torch_denoiser.pt"
        if mc.pc_dim:
            torch.save(enc.state_dict(), out / "torch_pc_encoder.pt")
            torch_files["pc_encoder"] = "torch_pc_encoder.pt"
        with torch.no_grad():
            save("x0", graph(*args).numpy())
        if quantize_int8(out / "denoiser.onnx", out / "denoiser_int8.onnx"):
            graphs["denoiser_int8"] = {**graphs["denoiser"], "file": "denoiser_int8.onnx"}
            feeds = {n: a.numpy() for n, a in zip(names, args)}
            with torch.no_grad():
                int8_accuracy["x0_relative_rms"] = int8_relative_rms(out / "denoiser_int8.onnx", feeds, graph(*args).numpy())
            # A whole seeded DDIM run (η = 0) from fixed noise, for the engine's sampler.
            alphas = D.cosine_alphas_cumprod(cfg.diffusion.train_steps, cfg.diffusion.cosine_s)
            noise = torch.randn(1, T, Fm, generator=g)
            cond = args[2:]
            sample = D.ddim_sample(lambda x, tt: graph(x, torch.tensor([float(tt)]), *cond), (1, T, Fm), alphas,
                                   cfg.diffusion.sample_steps, eta=0.0, init_noise=noise)
            save("ddim_init_noise", noise.numpy()), save("ddim_sample", sample.numpy())

    manifest = {
        "format": "hmd2-model-package",
        "format_version": PACKAGE_FORMAT_VERSION,
        "name": name or run.name,
        "kind": {"regressor": "regressor", "motion_autoencoder": "motion_encoder"}.get(cfg.kind, "diffusion"),
        "fps": 60,
        "window": T,
        "feature_version": 1,
        "head_dim": mc.head_dim,
        "pc_dim": mc.pc_dim,
        "image_dim": mc.image_dim,
        "motion_dim": Fm,
        "motion": "local rotations, 6D = first two columns [r00,r10,r20,r01,r11,r21] per joint; root in the window's canonical frame",
        "skeleton": skeleton,
        "normalization": {"where": "inside the graphs", **{k: v.tolist() for k, v in stats.items()}},
        "graphs": graphs,
        "conditions": {"pc": bool(mc.pc_dim) and cfg.kind == "diffusion", "image": bool(mc.image_dim)},
        # Sampling defaults of the engine; steps/guidance/temperature are chosen on the validation
        # split (see the model card), the golden DDIM run below always uses plain sampling.
        "defaults": {"steps": steps or cfg.diffusion.sample_steps, "eta": 0.0, "latency": 10,
                     "guidance": guidance, "temperature": temperature},
        "schedule": None if cfg.kind in ("regressor", "motion_autoencoder") else {
            "type": "cosine", "train_steps": cfg.diffusion.train_steps, "s": cfg.diffusion.cosine_s,
            "timesteps": "round(linspace(N-1, 0, S))",
            "alphas_cumprod": D.cosine_alphas_cumprod(cfg.diffusion.train_steps, cfg.diffusion.cosine_s).tolist()},
        "golden": {"files": golden, "tolerance": 1e-4, "ddim": {"steps": cfg.diffusion.sample_steps, "eta": 0.0}},
        "training": {"config": cfg.to_dict(), **training_split(cfg.data)},
    }
    if torch_files:
        manifest["torch"] = {**torch_files, "config": "training.config.model"}
    if int8_accuracy:
        manifest["int8"] = {"method": INT8_METHOD,
                            "vs_fp32_golden": int8_accuracy}
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1))
    return manifest


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--run", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--pc-ae")
    p.add_argument("--skeleton", help="skeleton.json of the training tensors (default: <data>/train/skeleton.json)")
    p.add_argument("--name")
    p.add_argument("--steps", type=int, help="default DDIM steps S (default: the training config's)")
    p.add_argument("--guidance", type=float, default=1.0, help="default classifier-free guidance weight on the PC")
    p.add_argument("--temperature", type=float, default=1.0, help="default initial-noise scale")
    a = p.parse_args()
    cfg, _ = load_run(pathlib.Path(a.run))
    skel = a.skeleton or str(pathlib.Path(cfg.data) / "train" / "skeleton.json")
    export(a.run, a.out, a.pc_ae, skel, a.name, steps=a.steps, guidance=a.guidance, temperature=a.temperature)


if __name__ == "__main__":
    main()
