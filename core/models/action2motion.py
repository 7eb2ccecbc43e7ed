"""Action2Motion baseline: a per-frame conditional temporal VAE built from GRUs.

Each step ``t`` is conditioned on the action (one-hot) and a time counter ``(t + 1) / T``:

* `Action2Motion.prior` — a 1-layer GRU over the previous pose gives a learned Gaussian
  ``p(z_t | x_<t)``;
* `Action2Motion.posterior` — a 1-layer GRU over the current pose gives ``q(z_t | x_≤t)``;
* `Action2Motion.decoder` — a 2-layer GRU maps the previous pose and ``z_t`` to pose ``t``.

Training feeds the real previous pose to every step (teacher forcing) and minimises the
per-frame reconstruction error plus ``kl_weight`` × KL(q ‖ p) (`kl_divergence`). Generation
runs the prior and decoder step by step, each step fed the pose it produced. Several persons
are one concatenated pose vector per frame. The output head is the ActFormer generator's
(`core.models.generator.shape_motion_output`); `validate_motion_fields` checks the config
fields the baselines share.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Literal

import torch
import torch.nn.functional as F
from torch import nn

from core.models.generator import shape_motion_output

Representation = Literal["limbs", "rot6d"]
REPRESENTATION_CHANNELS = {"limbs": 3, "rot6d": 6}


def validate_motion_fields(cfg, name: str) -> None:
    """Check the fields every baseline config shares; raise ValueError naming ``name.field``."""
    for field_name in ("num_classes", "vertices", "persons", "frames"):
        value = getattr(cfg, field_name)
        if not isinstance(value, int) or value < 1:
            raise ValueError(f"{name}.{field_name} must be a positive integer, got {value!r}")
    if cfg.representation not in REPRESENTATION_CHANNELS:
        raise ValueError(
            f"{name}.representation must be 'limbs' or 'rot6d', got {cfg.representation!r}"
        )
    expected = REPRESENTATION_CHANNELS[cfg.representation]
    if cfg.channels != expected:
        raise ValueError(
            f"{name}.channels is {cfg.channels}, but representation {cfg.representation!r} "
            f"has {expected} channels per vertex"
        )
    if cfg.vertices < 2:
        raise ValueError(
            f"{name}.vertices must be at least 2 (root + one limb), got {cfg.vertices}"
        )


def frame_vectors(x: torch.Tensor, cfg, name: str) -> torch.Tensor:
    """Motion ``(N, P, T, V, C)`` → one concatenated pose vector per frame ``(N, T, P·V·C)``;
    ValueError naming the model ``name`` when ``x`` does not fit ``cfg``."""
    expected = (cfg.persons, cfg.vertices, cfg.channels)
    if x.dim() != 5 or (x.shape[1], x.shape[3], x.shape[4]) != expected:
        raise ValueError(
            f"{name} expects motion (N, {cfg.persons}, T, {cfg.vertices}, {cfg.channels}), "
            f"got {tuple(x.shape)}"
        )
    return x.transpose(1, 2).reshape(x.shape[0], x.shape[2], -1)


def kl_divergence(
    mu_q: torch.Tensor, logvar_q: torch.Tensor, mu_p: torch.Tensor, logvar_p: torch.Tensor
) -> torch.Tensor:
    """KL(N(μ_q, σ_q²) ‖ N(μ_p, σ_p²)) per element:
    ``½ (log σ_p² − log σ_q² + (σ_q² + (μ_q − μ_p)²) / σ_p² − 1)``."""
    return 0.5 * (
        logvar_p - logvar_q + (logvar_q.exp() + (mu_q - mu_p) ** 2) / logvar_p.exp() - 1.0
    )


@dataclass
class Action2MotionConfig:
    """Sizes and loss weight of the temporal VAE; defaults are the published ones.

    ``lr``, ``batch_size`` and ``iterations`` are the published training settings, kept here
    so a trainer can offer them as this model's defaults.
    """

    num_classes: int
    vertices: int = 25
    channels: int = 3
    persons: int = 1
    frames: int = 60
    representation: Representation = "limbs"
    hidden: int = 128
    latent: int = 30
    prior_layers: int = 1
    posterior_layers: int = 1
    decoder_layers: int = 2
    kl_weight: float = 0.01  # 0.001 for HumanAct12-style data
    lr: float = 2e-4
    batch_size: int = 128
    iterations: int = 50_000

    def __post_init__(self) -> None:
        validate_motion_fields(self, "Action2MotionConfig")
        for name in ("hidden", "latent", "prior_layers", "posterior_layers", "decoder_layers"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(
                    f"Action2MotionConfig.{name} must be a positive integer, got {value!r}"
                )
        if not self.kl_weight >= 0:
            raise ValueError(f"Action2MotionConfig.kl_weight must be >= 0, got {self.kl_weight}")

    @property
    def pose_size(self) -> int:
        """Length of one frame's vector: all persons' poses concatenated."""
        return self.persons * self.vertices * self.channels

    def to_dict(self) -> dict:
        return asdict(self)


class _GaussianGRU(nn.Module):
    """GRU over per-step inputs, then a linear map to ``(μ, log σ²)`` of a diagonal Gaussian."""

    def __init__(self, n_in: int, hidden: int, layers: int, latent: int) -> None:
        super().__init__()
        self.embed = nn.Linear(n_in, hidden)
        self.gru = nn.GRU(hidden, hidden, layers, batch_first=True)
        self.out = nn.Linear(hidden, 2 * latent)

    def forward(self, x: torch.Tensor, state: torch.Tensor | None = None):
        """``x (N, S, n_in)`` → ``μ, log σ² (N, S, latent)`` and the GRU state."""
        h, state = self.gru(self.embed(x), state)
        mu, logvar = self.out(h).chunk(2, dim=-1)
        return mu, logvar, state


class Action2Motion(nn.Module):
    """``forward(z, labels) -> (N, persons, T, vertices, channels)``.

    Args (forward):
        z: ``(N, T, latent)`` standard-normal noise; step ``t`` draws
            ``z_t = μ_p + σ_p · z[:, t]`` from the learned prior.
        labels: ``(N,)`` int64 action indices.
    """

    noise_kind = "gaussian"

    def __init__(self, cfg: Action2MotionConfig) -> None:
        super().__init__()
        self.cfg = cfg
        d, cond = cfg.pose_size, cfg.num_classes + 1  # one-hot action + time counter
        self.prior = _GaussianGRU(d + cond, cfg.hidden, cfg.prior_layers, cfg.latent)
        self.posterior = _GaussianGRU(d + cond, cfg.hidden, cfg.posterior_layers, cfg.latent)
        self.decoder_embed = nn.Linear(d + cfg.latent + cond, cfg.hidden)
        self.decoder = nn.GRU(cfg.hidden, cfg.hidden, cfg.decoder_layers, batch_first=True)
        self.head = nn.Linear(cfg.hidden, d)

    def noise_shape(self, frames: int) -> tuple[int, ...]:
        return (frames, self.cfg.latent)

    # --- shapes -------------------------------------------------------------------------

    def _condition(self, labels: torch.Tensor, frames: int, dtype: torch.dtype) -> torch.Tensor:
        """``(N, T, classes + 1)``: the action one-hot and the time counter ``(t + 1) / T``."""
        onehot = F.one_hot(labels, self.cfg.num_classes).to(dtype)
        onehot = onehot[:, None].expand(-1, frames, -1)
        counter = torch.arange(1, frames + 1, dtype=dtype, device=labels.device) / frames
        return torch.cat([onehot, counter[None, :, None].expand(len(labels), -1, -1)], dim=-1)

    def _to_motion(self, h: torch.Tensor) -> torch.Tensor:
        """Decoder states ``(N, T, hidden)`` → motion ``(N, P, T, V, C)``."""
        cfg = self.cfg
        n, t = h.shape[:2]
        x = self.head(h).view(n, t, cfg.persons, cfg.vertices, cfg.channels)
        return shape_motion_output(x.transpose(1, 2), cfg.representation)

    def _flatten(self, x: torch.Tensor) -> torch.Tensor:
        return frame_vectors(x, self.cfg, "Action2Motion")

    # --- training (teacher forcing) -----------------------------------------------------

    def teacher_forced(self, x: torch.Tensor, labels: torch.Tensor) -> dict[str, torch.Tensor]:
        """Prior and posterior over all steps of a real batch ``x (N, P, T, V, C)``.

        Step t's prior sees real pose ``t - 1`` (zeros before the first frame), its posterior
        real pose ``t``. Returns ``mu_q, logvar_q, mu_p, logvar_p``, each ``(N, T, latent)``.
        """
        frames = self._flatten(x)
        cond = self._condition(labels, frames.shape[1], frames.dtype)
        previous = F.pad(frames, (0, 0, 1, 0))[:, :-1]
        mu_p, logvar_p, _ = self.prior(torch.cat([previous, cond], dim=-1))
        mu_q, logvar_q, _ = self.posterior(torch.cat([frames, cond], dim=-1))
        return {"mu_q": mu_q, "logvar_q": logvar_q, "mu_p": mu_p, "logvar_p": logvar_p}

    def decode_teacher_forced(
        self, x: torch.Tensor, labels: torch.Tensor, z: torch.Tensor
    ) -> torch.Tensor:
        """Decode latents ``z (N, T, latent)`` with real previous poses from ``x``; returns
        ``(N, P, T, V, C)`` whose frame t depends on ``x`` only through frames ``< t``."""
        frames = self._flatten(x)
        cond = self._condition(labels, frames.shape[1], frames.dtype)
        previous = F.pad(frames, (0, 0, 1, 0))[:, :-1]
        h, _ = self.decoder(self.decoder_embed(torch.cat([previous, z, cond], dim=-1)))
        return self._to_motion(h)

    def training_loss(
        self, x: torch.Tensor, labels: torch.Tensor, generator: torch.Generator | None = None
    ) -> tuple[torch.Tensor, dict[str, float]]:
        """Reconstruction MSE + ``kl_weight`` × KL(q ‖ p) on a real batch ``x (N, P, T, V, C)``.

        The KL is summed over latent channels and averaged over samples and frames.
        """
        dist = self.teacher_forced(x, labels)
        eps = torch.randn(dist["mu_q"].shape, generator=generator, device=x.device)
        z = dist["mu_q"] + (0.5 * dist["logvar_q"]).exp() * eps.to(x.dtype)
        reconstruction = F.mse_loss(self.decode_teacher_forced(x, labels, z), x)
        kl = kl_divergence(**dist).sum(-1).mean()
        loss = reconstruction + self.cfg.kl_weight * kl
        terms = {"loss": loss.item(), "reconstruction": reconstruction.item(), "kl": kl.item()}
        return loss, terms

    # --- generation ---------------------------------------------------------------------

    def forward(self, z: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
        n, frames = labels.shape[0], z.shape[1]
        if z.shape != (n, frames, self.cfg.latent):
            raise ValueError(
                f"Action2Motion noise must be (N, T, {self.cfg.latent}) with N = {n}, "
                f"got {tuple(z.shape)}"
            )
        cond = self._condition(labels, frames, z.dtype)
        pose = z.new_zeros(n, 1, self.cfg.pose_size)
        prior_state = decoder_state = None
        outputs = []
        for t in range(frames):
            c = cond[:, t : t + 1]
            mu_p, logvar_p, prior_state = self.prior(torch.cat([pose, c], -1), prior_state)
            z_t = mu_p + (0.5 * logvar_p).exp() * z[:, t : t + 1]
            step = self.decoder_embed(torch.cat([pose, z_t, c], dim=-1))
            h, decoder_state = self.decoder(step, decoder_state)
            motion = self._to_motion(h)  # (N, P, 1, V, C)
            outputs.append(motion)
            pose = self._flatten(motion)
        return torch.cat(outputs, dim=2)
