"""A shuffling sampler whose order depends only on (seed, epoch), resumable mid-epoch.

Lightning calls ``set_epoch`` on samplers that have it; a run resumed at an epoch
boundary therefore sees the same order as an uninterrupted one (a DataLoader's own
generator would restart from its seed). A run resumed mid-epoch calls ``resume(epoch,
consumed, per_epoch)`` first: that epoch's order then starts after its first ``consumed`` indices,
so the remaining batches are the ones the uninterrupted run trained on. ``resume`` also
sets the epoch: Lightning makes a resumed run's first iterator before it calls
``set_epoch``, and with data workers that iterator draws its indices at once (a stale
epoch would replay epoch 0's order from its start).
"""

from __future__ import annotations

import torch
from torch.utils.data import Sampler


class EpochShuffleSampler(Sampler[int]):
    def __init__(self, n: int, seed: int = 0):
        self.n, self.seed, self.epoch = n, seed, 0
        self._resume: tuple[int, int] | None = None  # (epoch, indices already consumed)

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def resume(self, epoch: int, consumed: int, per_epoch: int) -> None:
        """Start at the index after the first ``consumed`` of ``epoch``'s order (once), an
        epoch training on ``per_epoch`` indices; a finished epoch (``consumed >=
        per_epoch``) resumes at the start of the next one."""
        epoch, consumed = int(epoch), int(consumed)
        if consumed >= per_epoch:
            epoch, consumed = epoch + 1, 0
        self.epoch = epoch
        self._resume = (epoch, consumed) if consumed > 0 else None

    def order(self, epoch: int) -> list[int]:
        g = torch.Generator().manual_seed(self.seed * 1_000_003 + epoch)
        return torch.randperm(self.n, generator=g).tolist()

    def __iter__(self):
        order = self.order(self.epoch)
        if self._resume is not None and self._resume[0] == self.epoch:
            order = order[self._resume[1] :]
            self._resume = None
        return iter(order)

    def __len__(self) -> int:
        return self.n
