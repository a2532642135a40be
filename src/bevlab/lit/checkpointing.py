"""Checkpoints that survive interruptions.

- ``AtomicCheckpointIO``: a checkpoint is written to a temporary file and renamed, so a
  process killed while saving leaves the previous ``last.ckpt`` intact, never a torn one.
- ``SaveOnInterrupt``: on SIGTERM (Lightning stops at the next batch boundary and raises
  ``SIGTERMException``) or Ctrl-C, save ``last.ckpt`` at the current step before exiting,
  so that rerunning the same command resumes there. Exit codes: SIGTERM 143 (128 + 15,
  raised by ``bevlab.run``), Ctrl-C 1 (Lightning's own exit).
"""

from __future__ import annotations

import os
from pathlib import Path

import lightning as L
import torch
from lightning.pytorch.plugins.io import TorchCheckpointIO
from lightning.pytorch.utilities.exceptions import SIGTERMException


class AtomicCheckpointIO(TorchCheckpointIO):
    def save_checkpoint(self, checkpoint, path, storage_options=None) -> None:
        path = Path(path)
        tmp = path.with_name(f".{path.name}.tmp")
        super().save_checkpoint(checkpoint, tmp, storage_options)
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)


class SaveOnInterrupt(L.Callback):
    def __init__(self, path: Path):
        super().__init__()
        self.path = Path(path)

    def on_exception(self, trainer: L.Trainer, pl_module, exception: BaseException) -> None:
        if not isinstance(exception, (SIGTERMException, KeyboardInterrupt)):
            return  # a failure: keep the last good checkpoint, do not save this state
        what = "SIGTERM" if isinstance(exception, SIGTERMException) else "interrupt"
        trainer.save_checkpoint(self.path)
        print(
            f"{what} at step {trainer.global_step}: saved {self.path}; "
            f"rerun the same command to resume",
            flush=True,
        )


def load_prefixed_weights(
    module: torch.nn.Module, path: str | Path, prefix: str, what: str
) -> None:
    """Load the ``prefix``-ed weights of a Lightning checkpoint (``state_dict`` keys such as
    ``model.*``) into ``module``; a missing or an unexpected key, or a shape mismatch, is a
    ValueError naming the file, ``what`` did not match, and the keys."""
    state = torch.load(path, map_location="cpu", weights_only=True)
    state = state.get("state_dict", state)
    loaded = {k[len(prefix) :]: v for k, v in state.items() if k.startswith(prefix)}
    own = module.state_dict()
    missing = [k for k in own if k not in loaded]
    unexpected = [k for k in loaded if k not in own]
    shapes = [
        f"{k} {tuple(loaded[k].shape)} vs {tuple(v.shape)}"
        for k, v in own.items()
        if k in loaded and loaded[k].shape != v.shape
    ]
    if missing or unexpected or shapes:
        raise ValueError(
            f"{path}: {what}: missing {missing[:5]}, unexpected {unexpected[:5]}, shape "
            f"(checkpoint vs model) {shapes[:5]} ({len(missing)} missing, "
            f"{len(unexpected)} unexpected, {len(shapes)} shapes)"
        )
    module.load_state_dict(loaded)
