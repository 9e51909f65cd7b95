"""Shapes, conditioning, schedule and sampler properties of the training package."""
import numpy as np
import pytest

torch = pytest.importorskip("torch")

from hmd2_training.config import ModelConfig
from hmd2_training import diffusion as D
from hmd2_training.model import Denoiser, HeadOnlyRegressor, PCAutoencoder

TINY = ModelConfig(n_joints=3, window=16, width=32, layers=2, heads=2, encoder_hidden=48, dropout=0.0)


def inputs(cfg, B=2):
    g = torch.Generator().manual_seed(0)
    T = cfg.window
    return dict(x_t=torch.randn(B, T, cfg.motion_dim, generator=g), t=torch.tensor([10.0, 500.0][:B]),
                head=torch.randn(B, T, cfg.head_dim, generator=g), pc=torch.randn(B, T, cfg.pc_dim, generator=g),
                pc_keep=torch.ones(B), image=torch.zeros(B, T, cfg.image_dim), image_keep=torch.zeros(B))


def test_pc_autoencoder_shapes_and_range():
    ae = PCAutoencoder()
    v = torch.rand(4, 10, 10, 10) * 0.1
    z = ae.encode(v)
    assert z.shape == (4, 128)
    with torch.no_grad():
        r = ae(v)
    assert r.shape == v.shape and float(r.min()) >= 0 and float(r.max()) <= 0.1 + 1e-6


def test_pc_autoencoder_learns_floor_heights():
    # Grids holding one horizontal plane of points at different heights (like a floor).
    torch.manual_seed(0)
    k = torch.arange(10).float()
    grids = []
    for h in torch.linspace(1.5, 7.5, 12):
        d = ((k - h).abs() * 0.2).clamp(max=0.1)           # distance from each voxel layer to the plane
        grids.append(d.view(1, 1, 10).expand(10, 10, 10))
    v = torch.stack(grids)
    ae = PCAutoencoder()
    opt = torch.optim.Adam(ae.parameters(), lr=1e-3)
    loss0 = None
    for _ in range(150):
        loss = torch.nn.functional.mse_loss(ae.decode_closeness(ae.encode(v)), ae.closeness(v))
        loss0 = loss0 if loss0 is not None else float(loss)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert float(loss) < 0.3 * loss0


def test_denoiser_shapes_and_pc_dropout_uses_null_feature():
    torch.manual_seed(0)
    m = Denoiser(TINY).eval()
    for blk in m.blocks:  # adaLN-Zero starts as identity; perturb so conditions matter
        torch.nn.init.normal_(blk.ada.weight, std=0.1)
    torch.nn.init.normal_(m.final_ada.weight, std=0.1)
    a = inputs(TINY)
    y = m(**a)
    assert y.shape == a["x_t"].shape
    dropped = dict(a, pc_keep=torch.zeros(2))
    other_pc = dict(dropped, pc=torch.randn_like(a["pc"]))
    # With the PC dropped, the PC input has no influence.
    assert torch.allclose(m(**dropped), m(**other_pc), atol=1e-6)
    assert not torch.allclose(m(**a), m(**dict(a, pc=torch.randn_like(a["pc"]))), atol=1e-4)


def test_layers_are_initialised_independently():
    m = Denoiser(TINY)
    w0, w1 = m.blocks[0].attn.qkv.weight, m.blocks[1].attn.qkv.weight
    assert not torch.equal(w0, w1)


def test_no_pc_model_has_no_pc_input():
    cfg = ModelConfig(**{**TINY.__dict__, "pc_dim": 0})
    m = Denoiser(cfg)
    assert m.encoder[0].in_features == cfg.motion_dim + cfg.head_dim
    a = inputs(cfg)
    assert m(**a).shape == a["x_t"].shape


def test_dropping_the_pc_input_equals_the_full_model_with_the_pc_dropped():
    from hmd2_training.ablate import drop_pc
    torch.manual_seed(0)
    full = Denoiser(TINY).eval()
    for blk in full.blocks:
        torch.nn.init.normal_(blk.ada.weight, std=0.1)
    torch.nn.init.normal_(full.null_pc, std=1.0)  # a learned, non-zero null feature
    nopc_cfg = ModelConfig(**{**TINY.__dict__, "pc_dim": 0})
    nopc = Denoiser(nopc_cfg).eval()
    nopc.load_state_dict(drop_pc(full.state_dict(), TINY))
    a = inputs(TINY)
    dropped = full(**dict(a, pc_keep=torch.zeros(2)))
    assert torch.allclose(nopc(**dict(a, pc=torch.zeros(2, TINY.window, 0))), dropped, atol=1e-5)
    assert not torch.allclose(full(**a), dropped, atol=1e-4)  # the PC did matter
    with pytest.raises(ValueError, match="encoder.0.weight"):
        drop_pc(nopc.state_dict(), TINY)


def test_adding_a_zero_pc_input_keeps_the_no_pc_model_and_then_learns_from_the_pc():
    from hmd2_training.ablate import add_pc
    torch.manual_seed(0)
    nopc_cfg = ModelConfig(**{**TINY.__dict__, "pc_dim": 0})
    nopc = Denoiser(nopc_cfg).eval()
    for blk in nopc.blocks:
        torch.nn.init.normal_(blk.ada.weight, std=0.1)
    full = Denoiser(TINY).eval()
    full.load_state_dict(add_pc(nopc.state_dict(), nopc_cfg, TINY.pc_dim))
    a = inputs(TINY)
    want = nopc(**dict(a, pc=torch.zeros(2, TINY.window, 0)))
    for keep in (torch.ones(2), torch.zeros(2)):
        assert torch.allclose(full(**dict(a, pc_keep=keep)), want, atol=1e-6)
    # The PC columns start at zero but get a gradient, so training can use the PC.
    full(**a).square().sum().backward()
    at = TINY.motion_dim + TINY.head_dim
    assert full.encoder[0].weight.grad[:, at:at + TINY.pc_dim].abs().sum() > 0
    with pytest.raises(ValueError, match="pc_dim"):
        add_pc(full.state_dict(), TINY, TINY.pc_dim)


def test_regressor_shapes():
    m = HeadOnlyRegressor(TINY)
    assert m(torch.randn(2, TINY.window, 18)).shape == (2, TINY.window, TINY.motion_dim)


def test_cosine_schedule():
    a = D.cosine_alphas_cumprod(1000)
    assert a.shape == (1000,) and np.all(np.diff(a) < 0) and 0.99 < a[0] <= 1 and a[-1] < 1e-3
    ts = D.ddim_timesteps(1000, 5)
    assert list(ts) == [999, 749, 500, 250, 0]


def test_ddim_recovers_x0_of_a_perfect_denoiser_and_inpaints():
    a = D.cosine_alphas_cumprod(1000)
    target = torch.randn(1, 8, 4)
    out = D.ddim_sample(lambda x, t: target, target.shape, a, steps=5, eta=0.5,
                        generator=torch.Generator().manual_seed(1))
    assert torch.allclose(out, target, atol=1e-5)
    known = torch.zeros_like(target)
    mask = torch.zeros_like(target)
    mask[:, :3] = 1
    out = D.ddim_sample(lambda x, t: target, target.shape, a, steps=3, known_x0=known, known_mask=mask,
                        generator=torch.Generator().manual_seed(1))
    assert torch.allclose(out[:, :3], known[:, :3]) and torch.allclose(out[:, 3:], target[:, 3:], atol=1e-5)


def test_ddim_is_deterministic_for_a_seed():
    a = D.cosine_alphas_cumprod(100)
    f = lambda x, t: 0.5 * x
    s1 = D.ddim_sample(f, (1, 4, 2), a, 4, eta=1.0, generator=torch.Generator().manual_seed(3))
    s2 = D.ddim_sample(f, (1, 4, 2), a, 4, eta=1.0, generator=torch.Generator().manual_seed(3))
    assert torch.equal(s1, s2)


def test_snapshot_average_and_candidates(tmp_path):
    from hmd2_training.select import average, candidates
    paths = []
    for i, v in enumerate([1.0, 3.0, 8.0]):
        p = tmp_path / f"{(i + 1) * 250}.pt"
        torch.save({"w": torch.full((2, 2), v), "b": torch.tensor([v])}, p)
        paths.append(p)
    avg = average(paths[1:])
    assert torch.equal(avg["w"], torch.full((2, 2), 5.5)) and torch.equal(avg["b"], torch.tensor([5.5]))
    c = candidates(paths, every=2, averages=[2, 9])
    assert list(c) == ["step750", "step250", "avg2-to750"]  # newest first; an average longer than the run is skipped
    assert c["avg2-to750"] == paths[1:]


def test_ema_update_is_a_per_parameter_lerp():
    from hmd2_training.train import ema_update
    model, ema = torch.nn.Linear(3, 2), torch.nn.Linear(3, 2)
    before = [p.detach().clone() for p in ema.parameters()]
    ema_update(ema, model, 0.9)
    for e, b, p in zip(ema.parameters(), before, model.parameters()):
        torch.testing.assert_close(e, 0.9 * b + 0.1 * p.detach())


def test_compacted_optimizer_state_resumes_in_float32():
    from hmd2_training.train import compact_optimizer_state
    w = torch.nn.Parameter(torch.randn(8, 8))
    opt = torch.optim.AdamW([w], lr=1e-3)
    (w ** 2).sum().backward()
    opt.step()
    st = compact_optimizer_state(opt.state_dict())
    assert st["state"][0]["exp_avg"].dtype == torch.bfloat16
    opt2 = torch.optim.AdamW([w], lr=1e-3)
    opt2.load_state_dict(st)
    got, ref = opt2.state[w]["exp_avg"], opt.state[w]["exp_avg"]
    assert got.dtype == torch.float32 and torch.allclose(got, ref, rtol=1e-2)
