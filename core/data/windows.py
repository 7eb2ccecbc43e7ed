"""Training windows: random fixed-length crops of labelled clips, as batches.

Short clips are extended by ping-pong repetition (0, 1, …, L-1, L-2, …, 1, 0, 1, …).
Optional square-root class sampling (class probability ∝ √count) for long-tailed data and a
random permutation of the persons of every sample (the paper's augmentation, §3.3).
All randomness comes from one ``torch.Generator`` whose state is checkpointed.
"""

from __future__ import annotations

import torch

from core.data.dataset import MotionDataset


def ping_pong_indices(length: int, frames: int, start: int = 0) -> torch.Tensor:
    """Frame indices ``start … start + frames - 1`` of the ping-pong extension of a clip."""
    if length == 1:
        return torch.zeros(frames, dtype=torch.int64)
    period = 2 * (length - 1)
    k = (torch.arange(frames) + start) % period
    return torch.where(k < length, k, period - k)


class WindowSampler:
    """Draws ``(batch, persons, frames, V, C)`` windows and their labels."""

    def __init__(
        self,
        dataset: MotionDataset,
        frames: int = 60,
        seed: int = 0,
        sqrt_class_sampling: bool = False,
        permute_persons: bool = True,
    ) -> None:
        self.dataset, self.frames = dataset, frames
        self.permute_persons = permute_persons
        self.generator = torch.Generator().manual_seed(seed)
        self.lengths = torch.tensor([c.shape[1] for c in dataset.clips])
        if sqrt_class_sampling:
            counts = dataset.class_counts().double()
            per_clip = counts.sqrt() / counts.clamp_min(1)
            self.weights = per_clip[dataset.labels]
        else:
            self.weights = None

    def sample(self, batch_size: int) -> tuple[torch.Tensor, torch.Tensor]:
        g = self.generator
        if self.weights is None:
            picks = torch.randint(len(self.dataset), (batch_size,), generator=g)
        else:
            picks = torch.multinomial(self.weights, batch_size, replacement=True, generator=g)
        rolls = torch.rand(batch_size, generator=g)
        windows = []
        for i, roll in zip(picks.tolist(), rolls.tolist(), strict=True):
            length = int(self.lengths[i])
            if length >= self.frames:
                start = int(roll * (length - self.frames + 1))
                idx = torch.arange(start, start + self.frames)
            else:  # any phase of the ping-pong extension
                idx = ping_pong_indices(length, self.frames, int(roll * max(2 * (length - 1), 1)))
            windows.append(self.dataset.clips[i][:, idx])
        batch = torch.stack(windows)  # (B, P, T, V, C)
        if self.permute_persons and batch.shape[1] > 1:
            order = torch.argsort(torch.rand(batch_size, batch.shape[1], generator=g), dim=1)
            batch = batch[torch.arange(batch_size)[:, None], order]
        return batch, self.dataset.labels[picks]

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {"generator": self.generator.get_state()}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        self.generator.set_state(state["generator"])
