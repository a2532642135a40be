"""What every dataset's LightningDataModule shares (``BEVDataModule``: modes, the labelled
fraction, evaluation splits, loaders, resuming mid-epoch); each dataset's own subclass
lives beside its reader (``bevlab.data.synthetic``, ``nuscenes``, ``kitti360``, ``vssim``).
A job's datamodule is its dataset config's ``dataset.datamodule`` (``build_datamodule``)."""

from __future__ import annotations

import abc

import lightning as L
import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf
from torch.utils.data import DataLoader

from bevlab.config import check_integer
from bevlab.data.collate import collate
from bevlab.data.frames import TargetConfig
from bevlab.data.sampler import EpochShuffleSampler
from bevlab.data.splits import check_label_fraction, label_fraction, spread_subset
from bevlab.geometry import BEVGrid

# training modes: RendBEV (no BEV labels), a density field's self-supervision (no BEV labels),
# BEV-supervised from scratch, fine-tuning a checkpoint on BEV labels
MODES = ("rendbev", "density", "supervised", "finetune")


class BEVDataModule(L.LightningDataModule, abc.ABC):
    """What every dataset shares: modes (rendbev: images + target frames, no BEV labels;
    density: the same, for a density field, whose val/test carry the reference frame's
    true depth (``depth_source=gt``) to be evaluated against; supervised / finetune: the
    labelled fraction with BEV labels), the label-fraction rule, val/test with BEV labels
    (and the reference frame's depth and PV labels for the rendering baselines), loaders;
    with ``target_images``, every sample with targets also has ``tgt_image``. Subclasses
    build a split with ``make_split``."""

    frames_per_sequence: int | None = None  # for the label-fraction rule (None: all)

    def __init__(
        self,
        mode: str = "rendbev",
        targets: dict | None = None,
        label_fraction: float = 1.0,
        fraction_rule: str = "first",
        batch_size: int = 8,
        num_workers: int = 2,
        seed: int = 0,
        max_val_samples: int | None = None,
        curve_samples: int | None = None,
        on_error: str = "stop",
        target_images: bool = False,
        grid: BEVGrid | None = None,
        viewpoint: str | None = None,
    ):
        super().__init__()
        if viewpoint is not None and not self.viewpoints:
            raise ValueError(
                f"eval.viewpoints: {type(self).__name__} has no other viewpoint (the "
                f"synthetic world renders them, VS-Sim holds 8)"
            )
        self.grid = grid
        if mode not in MODES:
            raise ValueError(f"mode: expected one of {MODES}, got '{mode}'")
        check_integer("data.batch_size", batch_size, 1)
        check_integer("data.num_workers", num_workers, 0)
        # null: the whole split (0 meant that, silently, once)
        check_integer("data.max_val_samples", max_val_samples, 1, optional=True)
        check_integer("data.curve_samples", curve_samples, 1, optional=True)
        self.mode, self.target_images = mode, target_images
        self.label_free = mode in ("rendbev", "density")  # training sees no BEV label
        self.targets = TargetConfig(**(targets or {}))
        check_label_fraction(label_fraction)
        self.fraction, self.fraction_rule = label_fraction, fraction_rule
        self.batch_size, self.num_workers = batch_size, num_workers
        self.seed, self.max_val_samples, self.on_error = seed, max_val_samples, on_error
        self.curve_samples = curve_samples
        self._resume_at: tuple[int, int] | None = None  # (epoch, samples consumed) of a resume

    @abc.abstractmethod
    def make_split(self, split: str, targets: TargetConfig, train: bool):
        """The dataset of ``split``: for training in this mode (``train``), or for evaluation."""

    def has_split(self, split: str) -> bool:
        return True

    def labelled(self, train_set) -> list[tuple[str, int]]:
        """The reference frames of ``train_set`` whose BEV labels training may use."""
        return label_fraction(
            train_set.index, self.fraction, self.fraction_rule, self.seed, self.frames_per_sequence
        )

    def setup(self, stage: str | None = None) -> None:
        """``fit`` (or None) builds the training set; every stage builds val and test."""
        if stage in (None, "fit"):
            self.train_set = self.make_split("train", self.targets, train=True)
            if not self.label_free:
                self.train_set = self.train_set.select(self.labelled(self.train_set))
        self.val_set = self.eval_set("val")
        self.test_set = self.eval_set("test") if self.has_split("test") else self.val_set
        self.curve_set = spread_subset(self.val_set, self.curve_samples)

    def eval_set(self, split: str):
        """The evaluation set of ``split``: BEV labels, and the reference frame as the only
        target (the baselines' PV labels and depth), up to ``max_val_samples``."""
        depth = "gt" if self.mode == "density" else "pred"
        ds = self.make_split(split, TargetConfig(offsets=(0,), depth_source=depth), train=False)
        return spread_subset(ds, self.max_val_samples)

    def _loader(self, ds, shuffle: bool) -> DataLoader:
        """Training (``shuffle``) or evaluation loader; an evaluation loader draws its
        workers' seed from its own generator, so validating during fit leaves the
        training's random stream as it is."""
        return DataLoader(
            ds,
            batch_size=self.batch_size,
            sampler=EpochShuffleSampler(len(ds), self.seed) if shuffle else None,
            num_workers=self.num_workers,
            collate_fn=collate,
            persistent_workers=self.num_workers > 0,
            drop_last=shuffle,
            generator=None if shuffle else torch.Generator().manual_seed(self.seed),
        )

    def train_dataloader(self) -> DataLoader:
        loader = self._loader(self.train_set, True)
        if self._resume_at is not None:
            loader.sampler.resume(*self._resume_at, per_epoch=len(loader) * self.batch_size)
        return loader

    def state_dict(self) -> dict:
        """Where training stands in its epoch, saved in every checkpoint: the epoch and
        the batches it has trained on (a resumed run skips them, ``load_state_dict``)."""
        if self.trainer is None:
            return {}
        loop = self.trainer.fit_loop
        return {
            "epoch": loop.epoch_progress.current.processed,
            "batches": loop.epoch_loop.batch_progress.current.processed,
            "batch_size": self.batch_size,
        }

    def load_state_dict(self, state: dict) -> None:
        if state:
            self._resume_at = (state["epoch"], state["batches"] * state["batch_size"])

    def val_dataloader(self) -> DataLoader:
        """What validation during fit reads (the learning curve, ``bevlab.lit.curve``):
        ``curve_set``, the whole val split when ``curve_samples`` is unset."""
        return self._loader(self.curve_set, False)

    def test_dataloader(self) -> DataLoader:
        return self._loader(self.test_set, False)

    def split_dataloader(self, split: str) -> DataLoader:
        """The whole evaluation split ``val`` or ``test`` (up to ``max_val_samples``)."""
        return self._loader(self.val_set if split == "val" else self.test_set, False)


def build_datamodule(
    dataset: DictConfig,
    data: DictConfig,
    ablation: DictConfig,
    *,
    mode: str,
    grid: BEVGrid,
    seed: int,
    rig: str | None = None,
) -> BEVDataModule:
    """``dataset.datamodule`` (its ``_target_``, a ``BEVDataModule``, with the dataset's
    own arguments) given the job's mode, grid, seed and ``data.*`` / ``ablation.*``
    arguments; with ``rig``, the val split alone, seen from that viewpoint
    (``eval.viewpoints``)."""
    node = dataset.get("datamodule")
    if node is None or not node.get("_target_"):
        raise ValueError(
            f"dataset.datamodule: dataset '{dataset.name}' names no datamodule "
            f"(expected a block with _target_: a bevlab.data.datamodule.BEVDataModule)"
        )
    # objects are passed after instantiation: Hydra would turn the grid into a config
    dm = instantiate(node, _partial_=True, _convert_="all")(
        mode=mode,
        grid=grid,
        viewpoint=rig,
        targets=OmegaConf.to_container(ablation.targets, resolve=True),
        label_fraction=ablation.label_fraction,
        batch_size=data.batch_size,
        num_workers=data.num_workers,
        seed=seed,
        max_val_samples=data.max_val_samples,
        curve_samples=data.get("curve_samples"),
        on_error=data.get("on_error", "stop"),
        target_images=mode == "density" or bool(data.get("target_images", False)),
    )
    if not isinstance(dm, BEVDataModule):
        raise ValueError(
            f"dataset.datamodule._target_: {node._target_} is a {type(dm).__name__}, "
            f"expected a bevlab.data.datamodule.BEVDataModule"
        )
    return dm
