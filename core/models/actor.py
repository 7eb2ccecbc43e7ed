"""ACTOR baseline: a Transformer VAE with one sequence-level latent per motion.

* `ActorEncoder` — the frames are embedded, a learned μ-token and σ-token of the action are
  put in front, sinusoidal positions are added and a Transformer encoder reads the sequence;
  its outputs at the two tokens are the posterior's ``μ`` and ``log σ²``.
* `ActorDecoder` — the latent plus a learned bias of the action is the only memory token;
  the queries are sinusoidal encodings of the frame indices, so any length T can be decoded;
  a Transformer decoder and a linear head give the poses.
* `Actor.training_loss` — reconstruction of the representation (weight 1), of the joint
  positions obtained by kinematics (weight 1), and KL to ``N(0, I)`` (weight 1e-5).

Several persons are one concatenated pose vector per frame.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F
from torch import nn

from core.models.action2motion import (
    Representation,
    frame_vectors,
    shape_motion_output,
    validate_motion_fields,
)
from core.models.generator import sinusoidal_table
from core.representations import limbs_to_joints, rot6d_translation_to_joints
from core.skeleton import NTU25, SMPL24, Skeleton


@dataclass
class ActorConfig:
    """Sizes and loss weights; defaults are the published ones (``lr`` and ``batch_size``
    are the published training settings, kept for a trainer's defaults)."""

    num_classes: int
    vertices: int = 25
    channels: int = 3
    persons: int = 1
    frames: int = 60
    representation: Representation = "limbs"
    width: int = 256  # also the latent size
    feedforward: int = 1024
    heads: int = 4
    layers: int = 8
    dropout: float = 0.1
    representation_weight: float = 1.0
    joints_weight: float = 1.0
    kl_weight: float = 1e-5
    lr: float = 1e-4
    batch_size: int = 20

    def __post_init__(self) -> None:
        validate_motion_fields(self, "ActorConfig")
        for name in ("width", "feedforward", "heads", "layers"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"ActorConfig.{name} must be a positive integer, got {value!r}")
        if self.width % self.heads or self.width % 2:
            raise ValueError(
                f"ActorConfig.width {self.width} must be even and divisible by heads {self.heads}"
            )
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"ActorConfig.dropout must be in [0, 1), got {self.dropout}")
        for name in ("representation_weight", "joints_weight", "kl_weight"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"ActorConfig.{name} must be >= 0, got {getattr(self, name)}")

    @property
    def pose_size(self) -> int:
        return self.persons * self.vertices * self.channels

    def to_dict(self) -> dict:
        return asdict(self)


def gaussian_kl_to_standard(mu: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
    """KL(N(μ, σ²) ‖ N(0, I)) per sample, summed over the last axis:
    ``½ Σ (σ² + μ² − 1 − log σ²)``."""
    return 0.5 * (logvar.exp() + mu**2 - 1.0 - logvar).sum(-1)


def _encoder_layer(cfg: ActorConfig) -> nn.TransformerEncoderLayer:
    return nn.TransformerEncoderLayer(
        cfg.width, cfg.heads, cfg.feedforward, cfg.dropout, activation="gelu", batch_first=True
    )


class ActorEncoder(nn.Module):
    """``(x (N, T, P·V·C), labels (N,))`` → ``μ, log σ² (N, width)``."""

    def __init__(self, cfg: ActorConfig) -> None:
        super().__init__()
        self.embed = nn.Linear(cfg.pose_size, cfg.width)
        self.mu_token = nn.Parameter(torch.randn(cfg.num_classes, cfg.width))
        self.sigma_token = nn.Parameter(torch.randn(cfg.num_classes, cfg.width))
        self.dropout = nn.Dropout(cfg.dropout)
        self.transformer = nn.TransformerEncoder(
            _encoder_layer(cfg), cfg.layers, enable_nested_tensor=False
        )

    def forward(self, frames: torch.Tensor, labels: torch.Tensor):
        tokens = torch.cat(
            [self.mu_token[labels, None], self.sigma_token[labels, None], self.embed(frames)],
            dim=1,
        )  # (N, T + 2, W)
        table = sinusoidal_table(tokens.shape[1], tokens.shape[2]).to(tokens)
        h = self.transformer(self.dropout(tokens + table))
        return h[:, 0], h[:, 1]


class ActorDecoder(nn.Module):
    """``(z (N, width), labels (N,), frames T)`` → raw poses ``(N, T, P·V·C)``."""

    def __init__(self, cfg: ActorConfig) -> None:
        super().__init__()
        self.class_bias = nn.Parameter(torch.randn(cfg.num_classes, cfg.width))
        self.dropout = nn.Dropout(cfg.dropout)
        layer = nn.TransformerDecoderLayer(
            cfg.width, cfg.heads, cfg.feedforward, cfg.dropout, activation="gelu",
            batch_first=True,
        )  # fmt: skip
        self.transformer = nn.TransformerDecoder(layer, cfg.layers)
        self.head = nn.Linear(cfg.width, cfg.pose_size)

    def forward(self, z: torch.Tensor, labels: torch.Tensor, frames: int) -> torch.Tensor:
        memory = (z + self.class_bias[labels])[:, None]  # (N, 1, W)
        queries = sinusoidal_table(frames, z.shape[-1]).to(z)[None].expand(len(z), -1, -1)
        return self.head(self.transformer(self.dropout(queries), memory))


class Actor(nn.Module):
    """``forward(z, labels, frames=None) -> (N, persons, T, vertices, channels)``.

    Args (forward):
        z: ``(N, width)`` latent, standard normal for sampling.
        labels: ``(N,)`` int64 action indices.
        frames: length T to decode (``cfg.frames`` when None); any positive length works.

    Call it in eval mode for deterministic output (dropout is active in training mode).

    Args (constructor):
        skeleton: the joint hierarchy for the joint-position loss; default NTU-25 for limbs
            and SMPL-24 for rot6d when ``vertices`` is 25.
        bone_lengths: limbs only, ``(V,)`` or ``(P, V)`` bone lengths (entry 0 unused);
            default ones. Kept as a buffer, so a checkpoint restores the data's lengths.
        rest_offsets: rot6d only, ``(V - 1, 3)`` rest-pose offsets from each parent;
            default 0.1 along +y. Kept as a buffer.
    """

    noise_kind = "gaussian"

    def __init__(
        self,
        cfg: ActorConfig,
        skeleton: Skeleton | None = None,
        bone_lengths: torch.Tensor | None = None,
        rest_offsets: torch.Tensor | None = None,
    ) -> None:
        super().__init__()
        self.cfg = cfg
        joints = cfg.vertices if cfg.representation == "limbs" else cfg.vertices - 1
        if skeleton is None:
            if cfg.vertices != 25:
                raise ValueError(
                    f"Actor needs a skeleton for {cfg.vertices} vertices (built-in: 25 = "
                    "NTU-25 limbs or SMPL-24 + translation)"
                )
            skeleton = NTU25 if cfg.representation == "limbs" else SMPL24
        if skeleton.num_joints != joints:
            raise ValueError(
                f"Actor: skeleton {skeleton.name!r} has {skeleton.num_joints} joints, "
                f"representation {cfg.representation!r} with {cfg.vertices} vertices needs {joints}"
            )
        self.skeleton = skeleton
        if cfg.representation == "limbs":
            lengths = torch.ones(joints) if bone_lengths is None else torch.as_tensor(bone_lengths)
            if lengths.shape[-1] != joints:
                raise ValueError(
                    f"Actor: bone_lengths must end in {joints}, got {tuple(lengths.shape)}"
                )
            self.register_buffer("bone_lengths", lengths.float().clone())
        else:
            if rest_offsets is None:
                rest_offsets = torch.zeros(joints, 3)
                rest_offsets[1:, 1] = 0.1
            offsets = torch.as_tensor(rest_offsets)
            if offsets.shape != (joints, 3):
                raise ValueError(
                    f"Actor: rest_offsets must be ({joints}, 3), got {tuple(offsets.shape)}"
                )
            self.register_buffer("rest_offsets", offsets.float().clone())
        self.encoder = ActorEncoder(cfg)
        self.decoder = ActorDecoder(cfg)

    def noise_shape(self, frames: int) -> tuple[int, ...]:
        return (self.cfg.width,)

    def _flatten(self, x: torch.Tensor) -> torch.Tensor:
        return frame_vectors(x, self.cfg, "Actor")

    def joint_positions(self, motion: torch.Tensor) -> torch.Tensor:
        """``(N, P, T, V, C)`` → joints ``(N, P, T, J, 3)`` with the model's kinematics."""
        if self.cfg.representation == "limbs":
            return limbs_to_joints(motion, self.bone_lengths, self.skeleton)
        return rot6d_translation_to_joints(motion, self.rest_offsets, self.skeleton)

    def encode(self, x: torch.Tensor, labels: torch.Tensor):
        """Real motion ``(N, P, T, V, C)`` → posterior ``μ, log σ² (N, width)``."""
        return self.encoder(self._flatten(x), labels)

    def forward(
        self, z: torch.Tensor, labels: torch.Tensor, frames: int | None = None
    ) -> torch.Tensor:
        cfg = self.cfg
        frames = cfg.frames if frames is None else frames
        if z.shape != (labels.shape[0], cfg.width):
            raise ValueError(f"Actor noise must be (N, {cfg.width}), got {tuple(z.shape)}")
        x = self.decoder(z, labels, frames).view(len(z), frames, cfg.persons, cfg.vertices, -1)
        return shape_motion_output(x.transpose(1, 2), cfg.representation)

    def training_loss(
        self, x: torch.Tensor, labels: torch.Tensor, generator: torch.Generator | None = None
    ) -> tuple[torch.Tensor, dict[str, float]]:
        """Weighted sum of representation MSE, joint-position MSE and KL on ``x (N, P, T, V, C)``.

        The KL is summed over latent channels and averaged over samples.
        """
        cfg = self.cfg
        mu, logvar = self.encode(x, labels)
        eps = torch.randn(mu.shape, generator=generator, device=mu.device).to(mu.dtype)
        output = self(mu + (0.5 * logvar).exp() * eps, labels, x.shape[2])
        representation = F.mse_loss(output, x)
        joints = F.mse_loss(self.joint_positions(output), self.joint_positions(x))
        kl = gaussian_kl_to_standard(mu, logvar).mean()
        loss = (
            cfg.representation_weight * representation
            + cfg.joints_weight * joints
            + cfg.kl_weight * kl
        )
        terms = {
            "loss": loss.item(),
            "representation": representation.item(),
            "joints": joints.item(),
            "kl": kl.item(),
        }
        return loss, terms
