"""Configuration dataclasses: one place for every size and hyper-parameter.

Sizes are chosen for the engine's budget (docs/design.md §7): a window of T = 120 frames (2 s at
60 Hz; half of the Bandai-Namco clips are shorter than 4 s), width 256, 4 Transformer layers —
about 1 GFLOP per denoiser step, ~8 ms fp32 / ~3 ms int8 on one core of the dev machine.
"""
from dataclasses import dataclass, field, asdict


@dataclass
class ModelConfig:
    n_joints: int = 22          # the package's skeleton (Bandai-Namco: 22 joints)
    head_dim: int = 18          # hmd2-core head features, version 1
    pc_dim: int = 128           # PC autoencoder latent; 0 = no PC condition (the paper's ablation)
    image_dim: int = 0          # optional image embedding (0 = none)
    window: int = 120           # T frames per window
    width: int = 256            # latent width d
    layers: int = 4
    heads: int = 4
    ffn_mult: int = 4
    encoder_hidden: int = 512   # the MLP that maps a token down to the latent width
    dropout: float = 0.1

    @property
    def motion_dim(self) -> int:
        return self.n_joints * 6


@dataclass
class DiffusionConfig:
    train_steps: int = 1000     # N of the cosine schedule
    sample_steps: int = 5       # DDIM steps S (the paper's Tab. 3: MPJPE best at 5)
    eta: float = 0.0
    cosine_s: float = 0.008


@dataclass
class TrainConfig:
    data: str = "data/tensors"
    out: str = "runs/hmd2"
    kind: str = "diffusion"     # diffusion | diffusion_nopc | regressor | pc_autoencoder
    batch: int = 32
    lr: float = 2e-4
    weight_decay: float = 0.0
    max_steps: int = 20000
    max_minutes: float = 60.0
    decay_from_minutes: float = -1.0  # >= 0: cosine-decay lr to lr_final_frac·lr from here to max_minutes
    lr_final_frac: float = 0.05
    cond_drop_pc: float = 0.2   # probability of dropping the PC condition (classifier-free guidance)
    cond_drop_image: float = 0.2
    # Std of Gaussian noise added to the normalised PC feature of training windows (0 = none): an
    # information bottleneck, so the denoiser keeps the coarse scene (the floor) and cannot key on
    # the fine detail of one training scene. Never applied at validation or inference.
    pc_noise: float = 0.0
    velocity_loss: float = 1.0  # weight of the frame-to-frame rotation difference loss
    # Weight of the joint-position loss (EDGE's FK loss): the mean Euclidean error (m) of the
    # joints relative to the head, i.e. the MPJPE of the stitched body. 0 = rotations only.
    position_loss: float = 0.0
    # 1: L1 instead of MSE on the diffusion model's rotations and their frame-to-frame differences
    # (the head-only regressor's loss, which is always L1).
    l1_loss: int = 0
    # Fraction of each diffusion batch whose timestep is drawn from [t_focus_from, N) instead of
    # [0, N): the high-noise end, where the first DDIM step predicts x0 from (almost) pure noise.
    t_focus: float = 0.0
    t_focus_from: int = 900
    log_every: int = 50
    val_every: int = 200
    ckpt_every: int = 500
    snapshot_every: int = 0     # > 0: also keep the weights every N steps in <out>/snapshots/<step>.pt
    mirror: float = 0.0         # fraction of training windows mirrored left-right (mirror.py); 0 = none
    # Further tensor folders of the same clips (`hmd2 dataset --seed S`: other scenes, world frames
    # and SLAM noise; `--stoop-max-deg`: the trunk bent forward) whose train splits fill a fraction
    # extra_fraction of every batch, shared evenly. A single path (older configs) counts as one.
    extra_data: list = field(default_factory=list)
    extra_fraction: float = 0.0
    ema: float = 0.0            # > 0: decay per step of a weight EMA; model.pt and snapshots hold it
    seed: int = 0
    threads: int = 1            # torch threads per process (per rank under torchrun)
    device: str = "auto"        # auto | cpu | cuda (auto: CUDA when available)
    bf16: int = 1               # on CUDA, bf16 autocast of the forward pass (0 = float32); no effect on the CPU
    # How the windows of a batch are drawn: "iid" (each batch afresh from the seeded generator,
    # the shipped runs) or "epoch" (data.epoch_order: every window once per epoch).
    sampler: str = "iid"
    model: ModelConfig = field(default_factory=ModelConfig)
    diffusion: DiffusionConfig = field(default_factory=DiffusionConfig)

    def to_dict(self):
        return asdict(self)
