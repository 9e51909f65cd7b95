"""The networks: the PC autoencoder (paper, supplementary), the HMD² denoiser and the
head-only regressor baseline.

Denoiser token per frame = [noisy motion (J·6) ; head features (18) ; PC feature (128) ;
image feature (D)] → MLP down to the width → Transformer with adaLN-Zero timestep conditioning
(DiT; EDGE uses FiLM, the same idea) → linear back to J·6. Predicts x0.
"""
import math

import torch
from torch import nn
import torch.nn.functional as F

from .config import ModelConfig


class PCAutoencoder(nn.Module):
    """Voxel grid [B, 10, 10, 10] (metres, in [0, 0.1]) → 128-d feature, and back.

    Encoder: 4 conv layers 3×3×3 with 16/32/64/128 channels and ReLU, then an average pool.
    Decoder: transposed convolutions mirroring it. The network sees *closeness*
    `(0.1 − d) / 0.1` ∈ [0, 1] — 0 for the ~94 % of voxels with no point within 0.1 m — which
    a ReLU network fits far better than the raw distances (a sigmoid decoder on raw distances
    stalled at the constant-grid baseline in our first run).
    """

    def __init__(self, latent: int = 128):
        super().__init__()
        self.encoder = nn.Sequential(
            nn.Conv3d(1, 16, 3, padding=1), nn.ReLU(),             # 10³
            nn.Conv3d(16, 32, 3, stride=2, padding=1), nn.ReLU(),  # 5³
            nn.Conv3d(32, 64, 3, stride=2, padding=1), nn.ReLU(),  # 3³
            nn.Conv3d(64, latent, 3, padding=1), nn.ReLU(),        # 3³
            nn.AdaptiveAvgPool3d(1),
        )
        self.decoder = nn.Sequential(
            nn.ConvTranspose3d(latent, 64, 3), nn.ReLU(),                       # 1³ → 3³
            nn.ConvTranspose3d(64, 32, 3, stride=2, padding=1), nn.ReLU(),      # → 5³
            nn.ConvTranspose3d(32, 16, 4, stride=2, padding=1), nn.ReLU(),      # → 10³
            nn.ConvTranspose3d(16, 1, 3, padding=1),                            # → 10³
        )

    @staticmethod
    def closeness(voxels):
        return (0.1 - voxels) / 0.1

    def encode(self, voxels):
        return self.encoder(self.closeness(voxels).unsqueeze(1)).flatten(1)

    def decode_closeness(self, z):
        return self.decoder(z[:, :, None, None, None]).squeeze(1)

    def decode(self, z):
        return 0.1 - 0.1 * self.decode_closeness(z).clamp(0.0, 1.0)

    def forward(self, voxels):
        return self.decode(self.encode(voxels))


class PCEncoder(nn.Module):
    """The exported encoder: voxels [N, 10, 10, 10] → feature [N, 128]."""

    def __init__(self, ae: PCAutoencoder):
        super().__init__()
        self.ae = ae

    def forward(self, voxels):
        return self.ae.encode(voxels)


def timestep_embedding(t, dim: int):
    """Sinusoidal embedding of (float) timesteps [B] → [B, dim]."""
    half = dim // 2
    freqs = torch.exp(-math.log(10000.0) * torch.arange(half, dtype=torch.float32, device=t.device) / half)
    args = t.float()[:, None] * freqs[None]
    return torch.cat([torch.cos(args), torch.sin(args)], dim=-1)


def sinusoidal_positions(n: int, dim: int):
    pos = torch.arange(n, dtype=torch.float32)[:, None]
    i = torch.arange(dim // 2, dtype=torch.float32)[None]
    ang = pos / torch.pow(10000.0, 2 * i / dim)
    return torch.cat([torch.sin(ang), torch.cos(ang)], dim=-1)


class SelfAttention(nn.Module):
    def __init__(self, width: int, heads: int, dropout: float):
        super().__init__()
        self.heads = heads
        self.qkv = nn.Linear(width, 3 * width)
        self.proj = nn.Linear(width, width)
        self.dropout = dropout

    def forward(self, x):
        B, T, C = x.shape
        q, k, v = self.qkv(x).view(B, T, 3, self.heads, C // self.heads).permute(2, 0, 3, 1, 4)
        att = (q @ k.transpose(-2, -1)) / math.sqrt(C // self.heads)
        att = F.dropout(att.softmax(dim=-1), self.dropout, self.training)
        y = (att @ v).transpose(1, 2).reshape(B, T, C)
        return self.proj(y)


class Block(nn.Module):
    """Pre-norm Transformer block; with ``cond`` it is DiT's adaLN-Zero block."""

    def __init__(self, width: int, heads: int, ffn_mult: int, dropout: float, conditioned: bool):
        super().__init__()
        self.norm1 = nn.LayerNorm(width, elementwise_affine=not conditioned)
        self.attn = SelfAttention(width, heads, dropout)
        self.norm2 = nn.LayerNorm(width, elementwise_affine=not conditioned)
        self.mlp = nn.Sequential(nn.Linear(width, ffn_mult * width), nn.GELU(), nn.Dropout(dropout),
                                 nn.Linear(ffn_mult * width, width))
        self.ada = None
        if conditioned:
            self.ada = nn.Linear(width, 6 * width)
            nn.init.zeros_(self.ada.weight)
            nn.init.zeros_(self.ada.bias)

    def forward(self, x, cond=None):
        if self.ada is None:
            x = x + self.attn(self.norm1(x))
            return x + self.mlp(self.norm2(x))
        s1, b1, g1, s2, b2, g2 = self.ada(cond)[:, None].chunk(6, dim=-1)
        x = x + g1 * self.attn(self.norm1(x) * (1 + s1) + b1)
        return x + g2 * self.mlp(self.norm2(x) * (1 + s2) + b2)


def token_encoder(in_dim: int, hidden: int, width: int):
    return nn.Sequential(nn.Linear(in_dim, hidden), nn.SiLU(), nn.Linear(hidden, width))


class Denoiser(nn.Module):
    """x0-predicting denoiser. Inputs: x_t [B, T, J·6], t [B] (float timestep), head [B, T, 18]
    (normalised), pc [B, T, pc_dim], pc_keep [B] (1 = use the PC, 0 = dropped: a learned null
    feature replaces it), image [B, T, D], image_keep [B]. Output: x0 [B, T, J·6]."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        in_dim = cfg.motion_dim + cfg.head_dim + cfg.pc_dim + cfg.image_dim
        self.encoder = token_encoder(in_dim, cfg.encoder_hidden, cfg.width)
        self.register_buffer("positions", sinusoidal_positions(cfg.window, cfg.width), persistent=False)
        self.time = nn.Sequential(nn.Linear(cfg.width, cfg.width), nn.SiLU(), nn.Linear(cfg.width, cfg.width))
        # Independent initialisation per layer (nn.TransformerEncoder would deep-copy one layer).
        self.blocks = nn.ModuleList(
            [Block(cfg.width, cfg.heads, cfg.ffn_mult, cfg.dropout, conditioned=True) for _ in range(cfg.layers)])
        self.final_norm = nn.LayerNorm(cfg.width, elementwise_affine=False)
        self.final_ada = nn.Linear(cfg.width, 2 * cfg.width)
        nn.init.zeros_(self.final_ada.weight)
        nn.init.zeros_(self.final_ada.bias)
        self.out = nn.Linear(cfg.width, cfg.motion_dim)
        self.null_pc = nn.Parameter(torch.zeros(cfg.pc_dim))
        self.null_image = nn.Parameter(torch.zeros(cfg.image_dim))

    def forward(self, x_t, t, head, pc, pc_keep, image, image_keep):
        parts = [x_t, head]
        if self.cfg.pc_dim:
            k = pc_keep.view(-1, 1, 1)
            parts.append(k * pc + (1 - k) * self.null_pc)
        if self.cfg.image_dim:
            k = image_keep.view(-1, 1, 1)
            parts.append(k * image + (1 - k) * self.null_image)
        h = self.encoder(torch.cat(parts, dim=-1)) + self.positions[: x_t.shape[1]]
        c = self.time(timestep_embedding(t, self.cfg.width))
        for b in self.blocks:
            h = b(h, c)
        s, sh = self.final_ada(c)[:, None].chunk(2, dim=-1)
        return self.out(self.final_norm(h) * (1 + s) + sh)


class HeadOnlyRegressor(nn.Module):
    """AvatarPoser-style deterministic baseline: head features [B, T, 18] → rotations [B, T, J·6]."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        self.encoder = token_encoder(cfg.head_dim, cfg.encoder_hidden, cfg.width)
        self.register_buffer("positions", sinusoidal_positions(cfg.window, cfg.width), persistent=False)
        self.blocks = nn.ModuleList(
            [Block(cfg.width, cfg.heads, cfg.ffn_mult, cfg.dropout, conditioned=False) for _ in range(cfg.layers)])
        self.norm = nn.LayerNorm(cfg.width)
        self.out = nn.Linear(cfg.width, cfg.motion_dim)

    def forward(self, head):
        h = self.encoder(head) + self.positions[: head.shape[1]]
        for b in self.blocks:
            h = b(h)
        return self.out(self.norm(h))


class MotionAutoencoder(nn.Module):
    """The feature space of FID and Diversity (hmd2 eval): a window of local 6D rotations
    [B, T, J·6] (root in the window's canonical frame) → 64-d, and back. Trained on the training
    split only. Encoder: three strided 1-D convolutions over time, mean over time, linear."""

    def __init__(self, motion_dim: int, window: int, latent: int = 64, hidden: int = 256):
        super().__init__()
        self.window = window
        self.enc = nn.Sequential(
            nn.Conv1d(motion_dim, hidden, 5, stride=2, padding=2), nn.ReLU(),
            nn.Conv1d(hidden, hidden, 5, stride=2, padding=2), nn.ReLU(),
            nn.Conv1d(hidden, hidden, 5, stride=2, padding=2), nn.ReLU(),
        )
        self.to_latent = nn.Linear(hidden, latent)
        self.reduced = (window + 7) // 8
        self.from_latent = nn.Linear(latent, hidden * self.reduced)
        self.dec = nn.Sequential(
            nn.ReLU(), nn.Conv1d(hidden, hidden, 5, padding=2), nn.ReLU(),
            nn.Conv1d(hidden, motion_dim, 5, padding=2),
        )
        self.hidden = hidden

    def encode(self, motion):
        return self.to_latent(self.enc(motion.transpose(1, 2)).mean(dim=-1))

    def decode(self, z):
        h = self.from_latent(z).view(-1, self.hidden, self.reduced)
        h = F.interpolate(h, size=self.window, mode="linear", align_corners=False)
        return self.dec(h).transpose(1, 2)

    def forward(self, motion):
        return self.decode(self.encode(motion))


class MotionEncoder(nn.Module):
    """The exported encoder: motion [B, T, J·6] → feature [B, 64]."""

    def __init__(self, ae: MotionAutoencoder):
        super().__init__()
        self.ae = ae

    def forward(self, motion):
        return self.ae.encode(motion)
