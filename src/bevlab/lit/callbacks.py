"""Callbacks for what is not the loss: step timing and a checkpoint of the last good state."""

from __future__ import annotations

import time

import lightning as L


class StepTimer(L.Callback):
    """Splits the mean training step (seconds) into data wait, forward, render+loss and
    backward+optimiser; the module accumulates forward and render+loss in ``timing``."""

    def __init__(self, skip: int = 3):
        super().__init__()
        self.skip = skip
        self.data = self.total = 0.0
        self.n = 0
        self._end = None
        self._start = None

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx):
        now = time.perf_counter()
        if self._end is not None and batch_idx >= self.skip:
            self.data += now - self._end
        if batch_idx == self.skip:
            pl_module.timing.update(forward=0.0, render_loss=0.0, n=0)
        self._start = now

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        now = time.perf_counter()
        if batch_idx >= self.skip:
            self.total += now - self._start
            self.n += 1
        self._end = now

    def summary(self, pl_module) -> dict[str, float]:
        if self.n == 0:
            return {}
        t = pl_module.timing
        n = max(1, t["n"])
        fwd, rl = t["forward"] / n, t["render_loss"] / n
        step = self.total / self.n
        data = self.data / self.n
        return {
            "time/step": step + data,
            "time/data": data,
            "time/forward": fwd,
            "time/render_loss": rl,
            "time/backward_optimizer": max(0.0, step - fwd - rl),
        }
