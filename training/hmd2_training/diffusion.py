"""Cosine noise schedule, x0-prediction training target, and DDIM sampling with inpainting.

The engine (hmd2-infer) runs the same DDIM loop in Rust from the manifest's ``alphas_cumprod``;
the golden files written by export.py pin both to the same numbers.
"""
import math

import numpy as np
import torch


def cosine_alphas_cumprod(n_steps: int, s: float = 0.008) -> np.ndarray:
    """ᾱ_t for t = 0..N-1 (Nichol & Dhariwal), betas clipped at 0.999. float64."""
    f = lambda t: math.cos((t / n_steps + s) / (1 + s) * math.pi / 2) ** 2
    betas = np.array([min(1 - f(t + 1) / f(t), 0.999) for t in range(n_steps)], dtype=np.float64)
    return np.cumprod(1.0 - betas)


def ddim_timesteps(n_train: int, n_sample: int) -> np.ndarray:
    """Descending timesteps, evenly spaced from N-1 to 0 (both included when S > 1)."""
    if n_sample == 1:
        return np.array([n_train - 1], dtype=np.int64)
    return np.round(np.linspace(n_train - 1, 0, n_sample)).astype(np.int64)


def q_sample(x0, t, alphas_cumprod: torch.Tensor, noise):
    """x_t = sqrt(ᾱ_t) x0 + sqrt(1 - ᾱ_t) ε."""
    a = alphas_cumprod[t].view(-1, *([1] * (x0.dim() - 1))).to(x0.dtype)
    return a.sqrt() * x0 + (1 - a).sqrt() * noise


def ddim_step(x_t, x0_hat, a_t: float, a_prev: float, eta: float, noise=None):
    """One DDIM update from x_t to x_{t_prev} given the predicted x0."""
    eps = (x_t - math.sqrt(a_t) * x0_hat) / math.sqrt(1 - a_t)
    sigma = eta * math.sqrt((1 - a_prev) / (1 - a_t)) * math.sqrt(max(1 - a_t / a_prev, 0.0))
    x = math.sqrt(a_prev) * x0_hat + math.sqrt(max(1 - a_prev - sigma ** 2, 0.0)) * eps
    if sigma > 0 and noise is not None:
        x = x + sigma * noise
    return x


@torch.no_grad()
def ddim_sample(denoise, shape, alphas_cumprod: np.ndarray, steps: int, eta: float = 0.0,
                generator=None, known_x0=None, known_mask=None, init_noise=None, step_noises=None):
    """Samples x0. ``denoise(x_t, t_int) -> x0_hat``. Inpainting: where ``known_mask`` is 1 the
    predicted x0 is replaced by ``known_x0`` at every reverse step (EDGE / the paper's latency-h
    scheme). ``init_noise`` and ``step_noises`` allow reproducing a run exactly (golden files)."""
    ts = ddim_timesteps(len(alphas_cumprod), steps)
    x = init_noise if init_noise is not None else torch.randn(shape, generator=generator)
    for i, t in enumerate(ts):
        x0 = denoise(x, int(t))
        if known_mask is not None:
            x0 = known_mask * known_x0 + (1 - known_mask) * x0
        if i + 1 == len(ts):
            x = x0
            break
        a_t, a_prev = float(alphas_cumprod[t]), float(alphas_cumprod[ts[i + 1]])
        z = None
        if eta > 0:
            z = step_noises[i] if step_noises is not None else torch.randn(shape, generator=generator)
        x = ddim_step(x, x0, a_t, a_prev, eta, z)
    return x
