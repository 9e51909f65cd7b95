"""Training smoke test: `hmd2 dataset` on a few real clips → a few training steps of every model
kind → ONNX export → the Rust engine loads the package and runs `hmd2 infer`. Minutes, not hours."""
import json
import os
import pathlib
import subprocess

import numpy as np
import pytest

torch = pytest.importorskip("torch")
ort = pytest.importorskip("onnxruntime")

from hmd2_training.ablate import ablate
from hmd2_training.config import ModelConfig, TrainConfig
from hmd2_training.export import export
from hmd2_training.train import train

ROOT = pathlib.Path(__file__).resolve().parents[2]
BANDAI = ROOT.parent / "shared" / "data" / "bandai-namco"


def hmd2_binary():
    exe = ROOT / "target" / "debug" / "hmd2"
    if not exe.exists():
        subprocess.run(["cargo", "build", "-q", "-p", "hmd2-cli"], cwd=ROOT, check=True)
    return exe


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    if not BANDAI.is_dir():
        pytest.skip("../shared/data/bandai-namco not found")
    out = tmp_path_factory.mktemp("ds")
    subprocess.run([str(hmd2_binary()), "dataset", "--bvh", str(BANDAI), "--out", str(out), "--limit", "24",
                    "--window", "32", "--stride", "16"], check=True, capture_output=True)
    return out


@pytest.fixture(scope="module")
def stooped(dataset, tmp_path_factory):
    """The same clips with the trunk bent forward (`--stoop-max-deg`), for `extra_data`."""
    out = tmp_path_factory.mktemp("stooped")
    subprocess.run([str(hmd2_binary()), "dataset", "--bvh", str(BANDAI), "--out", str(out), "--limit", "24",
                    "--window", "32", "--stride", "16", "--stoop-min-deg", "20", "--stoop-max-deg", "40"],
                   check=True, capture_output=True)
    return out


def test_stooped_build_pairs_with_the_plain_one(dataset, stooped):
    names = sorted(p.name for p in (dataset / "sequences").iterdir())
    assert names == sorted(p.name for p in (stooped / "sequences").iterdir())
    for n in names[:4]:
        plain = json.loads((dataset / "sequences" / n / "hmd2.json").read_text())
        bent = json.loads((stooped / "sequences" / n / "hmd2.json").read_text())
        assert plain["stoop_deg"] == 0 and 20 <= bent["stoop_deg"] <= 40
        assert plain["T_world_clip"]["xyzw"] == bent["T_world_clip"]["xyzw"]  # the same draws
    a = np.load(dataset / "tensors" / "train" / "head_features.npy")
    b = np.load(stooped / "tensors" / "train" / "head_features.npy")
    assert a.shape == b.shape and np.abs(a - b).max() > 0.01


def small(kind, data, out):
    return TrainConfig(data=str(data / "tensors"), out=str(out), kind=kind, batch=4, max_steps=3, log_every=1,
                       val_every=1, ckpt_every=2, position_loss=0.5, t_focus=0.5, ema=0.9, mirror=0.5, pc_noise=0.5, model=ModelConfig(width=32, layers=1, heads=2, encoder_hidden=32,
                                                                     pc_dim=16, dropout=0.0))


def test_train_export_and_run_in_the_engine(dataset, stooped, tmp_path):
    torch.set_num_threads(1)
    ae = tmp_path / "pc_ae"
    train(small("pc_autoencoder", dataset, ae))
    for kind in ["diffusion", "diffusion_nopc", "regressor", "motion_autoencoder"]:
        run = tmp_path / kind
        cfg = small(kind, dataset, run)
        if kind == "diffusion":
            # Half of each batch from two more builds of the same clips, shared (their PC features
            # are encoded on the way); the regressor gets one folder as a plain string (old configs).
            cfg.extra_data, cfg.extra_fraction = [str(stooped / "tensors"), str(dataset / "tensors")], 0.5
        if kind == "regressor":
            cfg.extra_data, cfg.extra_fraction = str(stooped / "tensors"), 0.5
        train(cfg, pc_ae_dir=ae if kind == "diffusion" else None)
        log = [json.loads(l) for l in (run / "log.jsonl").read_text().splitlines()]
        assert log[-1]["step"] == 3 and np.isfinite(log[-1]["loss"])
        pkg = tmp_path / f"pkg_{kind}"
        m = export(run, pkg, ae if kind == "diffusion" else None, dataset / "tensors" / "train" / "skeleton.json")
        for g in m["graphs"].values():
            ort.InferenceSession(str(pkg / g["file"]))
        if kind == "motion_autoencoder":
            continue
        seq = sorted((dataset / "sequences").iterdir())[0]
        env = dict(os.environ, ORT_DYLIB_PATH=str(next(pathlib.Path(ort.__file__).parent.glob("capi/libonnxruntime.so.*"))))
        r = subprocess.run([str(hmd2_binary()), "infer", "--sequence", str(seq), "--model", str(pkg), "--steps", "2",
                            "--latency", "8", "--out", str(tmp_path / f"{kind}.glb")], env=env, capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        assert (tmp_path / f"{kind}.glb").stat().st_size > 1000

    # Resuming continues from the checkpoint instead of starting over.
    cfg = small("regressor", dataset, tmp_path / "regressor")
    cfg.max_steps = 5
    train(cfg)
    log = [json.loads(l) for l in (tmp_path / "regressor" / "log.jsonl").read_text().splitlines()]
    assert log[-1]["step"] == 5 and sum(1 for r in log if r["step"] == 1) == 1

    # The no-PC ablation starts from the full model's checkpoint and resumes as diffusion_nopc.
    ablate(tmp_path / "diffusion", tmp_path / "ablation")
    cfg = small("diffusion_nopc", dataset, tmp_path / "ablation")
    cfg.max_steps, cfg.l1_loss = 5, 1
    train(cfg)
    log = [json.loads(l) for l in (tmp_path / "ablation" / "log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in log] == [4, 5] and all(np.isfinite(r["loss"]) for r in log)


def test_mirror_of_real_windows(dataset):
    """On real windows: the estimated joint reflections keep every bone length, mirrored joint
    positions (head-relative) are exactly S p_{m(j)}, mirroring twice is the identity, and the
    mirrored head features still agree with the mirrored body's FK head (as the originals do)."""
    from hmd2_training import geometry as g
    from hmd2_training.data import Split
    from hmd2_training.mirror import S, Mirror

    split = Split(dataset / "tensors", "train")
    mirror = Mirror.from_split(split)
    sk = split.skeleton
    parents, head = sk["parents"], sk["groups"]["head"]
    mean_offsets = np.array(sk["mean_offsets"])
    np.testing.assert_allclose(mirror.offsets(mean_offsets), mean_offsets, atol=2e-3)  # a symmetric rig

    idx = np.arange(min(16, len(split)))
    motion, offsets = np.asarray(split.motion[idx]), split.bone_offsets[split.window_sequence[idx]]
    J = len(parents)

    def fk(m6, off):
        R = g.rot6d_to_matrix(m6.reshape(len(idx), -1, J, 6))
        out = [g.forward_kinematics(parents, off[b], R[b], np.zeros((R.shape[1], 3))) for b in range(len(idx))]
        return np.stack([o[0] for o in out]), np.stack([o[1] for o in out])

    p, G = fk(motion, offsets)
    pm, Gm = fk(mirror.motion(motion), mirror.offsets(offsets))
    rel, relm = p - p[:, :, head:head + 1], pm - pm[:, :, head:head + 1]
    np.testing.assert_allclose(relm, rel[:, :, mirror.m] @ S, atol=1e-5)
    np.testing.assert_allclose(mirror.motion(mirror.motion(motion)), motion, atol=1e-5)

    R_jh = g.quat_xyzw_to_matrix(np.array(sk["head_frame_xyzw"]))
    feats = np.asarray(split.head[idx])

    def head_angle_deg(Gh, f):
        R = g.rot6d_to_matrix(f[..., 3:9])
        c = (np.trace(np.swapaxes(Gh @ R_jh, -1, -2) @ R, axis1=-2, axis2=-1) - 1) / 2
        return np.degrees(np.arccos(np.clip(c, -1, 1)))

    before = head_angle_deg(G[:, :, head], feats)
    after = head_angle_deg(Gm[:, :, head], mirror.head_features(feats))
    assert np.median(before) < 1.0
    np.testing.assert_allclose(after, before, atol=0.05)
    assert np.abs(Mirror.voxels(np.asarray(split.voxels_u8[:4])) - np.asarray(split.voxels_u8[:4])[:, :, ::-1]).max() == 0
