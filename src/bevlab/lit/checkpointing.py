"""Checkpoints that survive interruptions.

- ``LastCheckpoint``: one file, ``last.ckpt``, written every ``every_n_steps`` steps and
  when training ends, whatever the step (Lightning's ``ModelCheckpoint(save_last=True)``
  skipped the final save when ``max_steps`` was not a multiple of the period, and wrote
  ``last-v1.ckpt`` beside an existing ``last.ckpt``).
- ``AtomicCheckpointIO``: a checkpoint is written to a temporary file and renamed, so a
  process killed while saving leaves the previous ``last.ckpt`` intact, never a torn one;
  a failed write (a full disk) removes its temporary file, and a full disk is a
  ``DiskFullError`` naming the folder and the space the checkpoint needs. Checkpoints are
  read with ``weights_only=True`` (tensors and plain containers: a pickled payload put in
  place of ``last.ckpt`` is refused, not run).
- ``SaveOnInterrupt``: on SIGTERM (noted by its handler; every rank stops at the end of
  the batch, raising ``SIGTERMException``) or Ctrl-C, save ``last.ckpt`` at the current step before exiting,
  so that rerunning the same command resumes there. Exit codes: SIGTERM 143 (128 + 15,
  raised by ``bevlab.jobs.fit``), Ctrl-C 1 (Lightning's own exit).
"""

from __future__ import annotations

import errno
import logging
import os
import pickle
import random
import shutil
import signal
import threading
from collections.abc import Callable
from pathlib import Path
from types import FrameType
from typing import Any

import lightning as L
import torch
from lightning.pytorch.plugins.io import TorchCheckpointIO
from lightning.pytorch.utilities.exceptions import SIGTERMException

from bevlab.formats.files import DiskFullError

log = logging.getLogger(__name__)


def tensor_bytes(obj) -> int:
    """Bytes of the tensors in a nested checkpoint dict (what its file needs, about)."""
    if isinstance(obj, torch.Tensor):
        return obj.numel() * obj.element_size()
    if isinstance(obj, dict):
        return sum(tensor_bytes(v) for v in obj.values())
    if isinstance(obj, (list, tuple)):
        return sum(tensor_bytes(v) for v in obj)
    return 0


def _free_bytes(folder: Path) -> float:
    try:
        return shutil.disk_usage(folder).free
    except OSError:
        return float("inf")  # unknown: not taken for a full disk


class AtomicCheckpointIO(TorchCheckpointIO):
    def save_checkpoint(self, checkpoint, path, storage_options=None) -> None:
        path = Path(path)
        tmp = path.with_name(f".{path.name}.tmp")
        try:
            super().save_checkpoint(checkpoint, tmp, storage_options)
            with open(tmp, "rb") as f:
                os.fsync(f.fileno())
            os.replace(tmp, path)
        except BaseException as e:
            tmp.unlink(missing_ok=True)
            needed = tensor_bytes(checkpoint)
            # torch's writer reports a full disk as a RuntimeError without the errno
            if isinstance(e, (OSError, RuntimeError)) and (
                getattr(e, "errno", None) == errno.ENOSPC or _free_bytes(path.parent) < needed
            ):
                raise DiskFullError(path, needed) from None
            raise

    def load_checkpoint(self, path, map_location=None, weights_only=None) -> dict:
        """``torch.load(..., weights_only=True)`` whatever Lightning or the environment
        asks; a file that is not a plain checkpoint is a ValueError naming it."""
        try:
            return torch.load(path, map_location=map_location or "cpu", weights_only=True)
        except FileNotFoundError:
            raise FileNotFoundError(f"{path}: checkpoint file is missing") from None
        except (pickle.UnpicklingError, RuntimeError, EOFError) as e:
            first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            raise ValueError(
                f"{path}: not a checkpoint bevlab can load safely (weights_only=True: {first}); "
                f"delete it to start the run over"
            ) from None


class RandomStateInCheckpoint:
    """LightningModule mixin: the torch and Python random states travel with the
    checkpoint, so a resumed run draws what an uninterrupted one would (e.g. the
    volumetric renderer's jitter). They are set again at the first training batch after
    the resume, once Lightning has made its data iterator (which draws a seed from the
    same generator)."""

    _rng_to_restore: dict | None = None

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        checkpoint["rng"] = {"torch": torch.get_rng_state(), "python": random.getstate()}
        super().on_save_checkpoint(checkpoint)  # type: ignore[misc]

    def on_load_checkpoint(self, checkpoint: dict) -> None:
        self._rng_to_restore = checkpoint.get("rng")
        super().on_load_checkpoint(checkpoint)  # type: ignore[misc]

    def on_train_batch_start(self, batch, batch_idx: int) -> None:
        if self._rng_to_restore is not None:
            torch.set_rng_state(self._rng_to_restore["torch"])
            random.setstate(self._rng_to_restore["python"])
            self._rng_to_restore = None


class ResumesInCheckpoint:
    """LightningModule mixin: ``resumed_at``, the global steps at which the run was
    resumed from its ``last.ckpt`` (one entry a resume, in order), travels with the
    checkpoint, so the run's record says that its wall time and peak RSS are those of
    the process since the last resume (``metrics.json``'s ``resumed_at``)."""

    resumed_at: tuple[int, ...] = ()

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        checkpoint["resumed_at"] = list(self.resumed_at)
        super().on_save_checkpoint(checkpoint)  # type: ignore[misc]

    def on_load_checkpoint(self, checkpoint: dict) -> None:
        self.resumed_at = (*checkpoint.get("resumed_at", ()), int(checkpoint["global_step"]))
        super().on_load_checkpoint(checkpoint)  # type: ignore[misc]


class LastCheckpoint(L.Callback):
    """Save ``path`` every ``every_n_steps`` training steps and at the end of training
    (unless that state, step and epoch, is on disk already: the end of training may close
    an epoch after the last step's save)."""

    def __init__(self, path: Path, every_n_steps: int):
        super().__init__()
        self.path, self.every = Path(path), int(every_n_steps)
        self.saved: tuple[int, int] | None = None  # (step, epoch) of the file

    def _save(self, trainer: L.Trainer) -> None:
        trainer.save_checkpoint(self.path, weights_only=False)  # all of it: a resume needs it
        self.saved = (trainer.global_step, trainer.current_epoch)

    def on_train_start(self, trainer: L.Trainer, pl_module) -> None:
        if trainer.ckpt_path is not None:  # resumed: that state is on disk already
            self.saved = (trainer.global_step, trainer.current_epoch)

    def on_train_batch_end(self, trainer: L.Trainer, *args) -> None:
        if self.every > 0 and trainer.global_step % self.every == 0:
            self._save(trainer)

    def on_train_end(self, trainer: L.Trainer, pl_module) -> None:
        if (trainer.global_step, trainer.current_epoch) != self.saved:
            self._save(trainer)


class SaveOnInterrupt(L.Callback):
    """Save ``last.ckpt`` on SIGTERM or Ctrl-C (module docstring). SIGTERM is taken by this
    callback's own handler, which only notes it: at the end of each training batch the
    ranks of a multi-process run agree (a max over ranks, one scalar) whether any received
    it, and all stop at that step together. Lightning's handler broadcasts from inside the
    signal handler, which deadlocks when the signal reaches a rank other than 0."""

    def __init__(self, path: Path):
        super().__init__()
        self.path = Path(path)
        self.sigterm = False
        self._before: Callable[[int, FrameType | None], Any] | int | None = None

    def on_train_start(self, trainer: L.Trainer, pl_module) -> None:
        self.sigterm = False
        if threading.current_thread() is threading.main_thread():  # signals: main thread only
            self._before = signal.signal(signal.SIGTERM, self._note_sigterm)

    def _note_sigterm(self, signum, frame) -> None:
        self.sigterm = True

    def on_train_batch_end(self, trainer: L.Trainer, *args) -> None:
        stop = self.sigterm
        if trainer.world_size > 1:
            flag = torch.tensor([float(stop)], device=trainer.strategy.root_device)
            stop = bool(trainer.strategy.reduce(flag, reduce_op="max"))
        if stop:
            raise SIGTERMException()

    def teardown(self, trainer: L.Trainer, pl_module, stage: str) -> None:
        if self._before is not None:
            signal.signal(signal.SIGTERM, self._before)
            self._before = None

    def on_exception(self, trainer: L.Trainer, pl_module, exception: BaseException) -> None:
        if not isinstance(exception, (SIGTERMException, KeyboardInterrupt)):
            return  # a failure: keep the last good checkpoint, do not save this state
        what = "SIGTERM" if isinstance(exception, SIGTERMException) else "interrupt"
        trainer.save_checkpoint(self.path, weights_only=False)  # every rank: a collective
        if trainer.is_global_zero:
            log.warning(
                "%s at step %d: saved %s; rerun the same command to resume",
                what,
                trainer.global_step,
                self.path,
            )
