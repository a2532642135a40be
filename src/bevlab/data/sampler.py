"""A shuffling sampler whose order depends only on (seed, epoch).

Lightning calls ``set_epoch`` on samplers that have it; a run resumed at an epoch
boundary therefore sees the same order as an uninterrupted one (a DataLoader's own
generator would restart from its seed)."""

from __future__ import annotations

import torch
from torch.utils.data import Sampler


class EpochShuffleSampler(Sampler[int]):
    def __init__(self, n: int, seed: int = 0):
        self.n, self.seed, self.epoch = n, seed, 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __iter__(self):
        g = torch.Generator().manual_seed(self.seed * 1_000_003 + self.epoch)
        return iter(torch.randperm(self.n, generator=g).tolist())

    def __len__(self) -> int:
        return self.n
