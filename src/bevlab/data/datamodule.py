"""LightningDataModules: what every dataset shares (``BEVDataModule``), the synthetic
world (``SyntheticDataModule``), nuScenes, KITTI-360 and VS-Sim; a job's datamodule is
its dataset config's ``dataset.datamodule`` (``build_datamodule``)."""

from __future__ import annotations

import abc
from pathlib import Path

import lightning as L
import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf
from torch.utils.data import DataLoader

from bevlab.data.collate import collate
from bevlab.data.kitti360 import SKYEYE_PITCH, Kitti360Index, Kitti360Sequences, labelled_ids
from bevlab.data.nuscenes import (
    PON_GRID,
    SEMI_BEVSEG_KEYFRAMES,
    NuScenesIndex,
    NuScenesSequences,
)
from bevlab.data.sampler import EpochShuffleSampler
from bevlab.data.synthetic import (
    SyntheticSequences,
    TargetConfig,
    check_label_fraction,
    label_fraction,
)
from bevlab.data.vssim import VSSimSequences, viewpoint_name
from bevlab.geometry import BEVGrid
from bevlab.world.generate import cache_root, generate
from bevlab.world.spec import DatasetSpec

# training modes: RendBEV (no BEV labels), a density field's self-supervision (no BEV labels),
# BEV-supervised from scratch, fine-tuning a checkpoint on BEV labels
MODES = ("rendbev", "density", "supervised", "finetune")


def spread_subset(ds, n: int | None):
    """``n`` samples of ``ds`` spread evenly over its index (every sequence and town
    represented), or ``ds`` itself when ``n`` is unset or not smaller."""
    if not n or len(ds) <= n:
        return ds
    step = len(ds) / n
    return ds.select([ds.index[int(i * step)] for i in range(n)])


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
        if batch_size < 1:
            raise ValueError(f"data.batch_size: expected >= 1, got {batch_size}")
        self.mode, self.target_images = mode, target_images
        self.label_free = mode in ("rendbev", "density")  # training sees no BEV label
        self.targets = TargetConfig(**(targets or {}))
        check_label_fraction(label_fraction)
        self.fraction, self.fraction_rule = label_fraction, fraction_rule
        self.batch_size, self.num_workers = batch_size, num_workers
        self.seed, self.max_val_samples, self.on_error = seed, max_val_samples, on_error
        if curve_samples is not None and curve_samples < 1:
            raise ValueError(f"data.curve_samples: expected an integer >= 1, got {curve_samples}")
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
            loader.sampler.resume(*self._resume_at)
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


class SyntheticDataModule(BEVDataModule):
    """The synthetic world: generated on first use into the cache keyed by the spec hash
    (or read from ``root``); a ``viewpoint`` renders its val split from that rig."""

    viewpoints = True

    def __init__(
        self,
        world: dict,
        cache_dir: str,
        root: str | None = None,
        gen_workers: int = 2,
        viewpoint: str | None = None,
        **kwargs,
    ):
        super().__init__(viewpoint=viewpoint, **kwargs)
        world = dict(world)
        if viewpoint is not None:  # a fixed viewpoint: no random rigs of training
            world.update(rig=viewpoint, splits={"val": world["splits"]["val"]}, rig_sampler=None)
        self.spec = DatasetSpec.from_dict(world)
        self.root = Path(root) if root else cache_root(cache_dir, self.spec)
        self.gen_workers = gen_workers

    def prepare_data(self) -> None:
        generate(self.spec, self.root, workers=self.gen_workers)

    def has_split(self, split: str) -> bool:
        return split in self.spec.splits

    def make_split(self, split: str, targets: TargetConfig, train: bool) -> SyntheticSequences:
        label_free = train and self.label_free
        return SyntheticSequences(
            self.root,
            split,
            targets,
            load_bev=not label_free,
            with_targets=label_free or not train,
            seed=self.seed,
            on_error=self.on_error,
            load_occupancy=label_free and self.spec.occupancy,
            target_images=self.target_images,
            load_speed=self.spec.speed,
        )


class NuScenesDataModule(BEVDataModule):
    """nuScenes in its native layout (``bevlab.data.nuscenes``): PON's train/val scenes,
    Semi-BEVseg's label fractions (the first int(p * 40) keyframes of each scene); the
    test split is PON's val."""

    frames_per_sequence = SEMI_BEVSEG_KEYFRAMES

    def __init__(
        self,
        root: str,
        version: str = "v1.0-trainval",
        labels_root: str | None = None,
        size: tuple[int, int] = (896, 448),
        depth_source: str = "metric3d_giant2",
        pv_source: str = "pseudo",
        target_frames: str = "keyframes",
        **kwargs,
    ):
        super().__init__(**kwargs)
        grid = self.grid
        if grid is not None and (grid.x, grid.y, grid.resolution) != (
            PON_GRID.x,
            PON_GRID.y,
            PON_GRID.resolution,
        ):
            raise ValueError(
                f"dataset.grid: PON's labels are x {list(PON_GRID.x)}, y {list(PON_GRID.y)} at "
                f"{PON_GRID.resolution} m (cell centres on PON's cell points, "
                f"bevlab.data.pon_labels); got x {list(grid.x)}, y {list(grid.y)} at "
                f"{grid.resolution} m"
            )
        self.target_frames = target_frames
        self.root, self.version = Path(root), version
        self.labels_root = Path(labels_root) if labels_root else self.root / "bevlab" / "pon_labels"
        self.size, self.depth_source, self.pv_source = tuple(size), depth_source, pv_source

    def prepare_data(self) -> None:
        self.nusc = NuScenesIndex(self.root, self.version)

    def has_split(self, split: str) -> bool:
        return split != "test"

    def make_split(self, split: str, targets: TargetConfig, train: bool) -> NuScenesSequences:
        if not hasattr(self, "nusc"):
            self.prepare_data()
        label_free = train and self.label_free
        rendering_inputs = (self.root / "bevlab" / "depth" / self.depth_source).is_dir()
        return NuScenesSequences(
            self.nusc,
            split,
            self.labels_root,
            size=self.size,
            targets=targets,
            load_bev=not label_free,
            with_targets=label_free or (not train and rendering_inputs),
            depth_source=self.depth_source,
            pv_source=self.pv_source,
            seed=self.seed,
            on_error=self.on_error,
            target_images=self.target_images,
            target_frames=self.target_frames,
        )


class Kitti360DataModule(BEVDataModule):
    """KITTI-360 with SkyEye's KITTI-360-BEV labels (``bevlab.data.kitti360``): SkyEye's
    train/val splits; the labelled fraction is SkyEye's percentage file (``fraction_rule:
    skyeye``) or bevlab's rules over the train split; the test split is val."""

    def __init__(
        self,
        root: str,
        labels_root: str | None,
        class_names: list[str],
        size: tuple[int, int] = (1408, 384),
        camera_height: float = 1.55,
        camera_pitch: float = SKYEYE_PITCH,
        label_resolution: float = 25.0 / 336.0,
        depth_source: str = "metric3d_giant2",
        pv_root: str | None = None,
        pv_source: str = "s4c",
        pv_format: str = "s4c",
        pv_to_bev: dict | None = None,
        **kwargs,
    ):
        super().__init__(**kwargs)
        self.root = Path(root)
        self.labels_root = Path(labels_root) if labels_root else self.root / "KITTI-360-BEV"
        self.reader = dict(
            grid=self.grid,
            class_names=list(class_names),
            size=tuple(size),
            camera_height=camera_height,
            camera_pitch=camera_pitch,
            label_resolution=label_resolution,
            depth_source=depth_source,
            pv_root=Path(pv_root) if pv_root else None,
            pv_source=pv_source,
            pv_format=pv_format,
            pv_to_bev=dict(pv_to_bev or {}),
        )

    def prepare_data(self) -> None:
        self.kitti = Kitti360Index(self.root, self.labels_root)

    def has_split(self, split: str) -> bool:
        return split != "test"

    def labelled(self, train_set: Kitti360Sequences) -> list[tuple[str, int]]:
        if self.fraction_rule != "skyeye":
            return super().labelled(train_set)
        wanted = labelled_ids(self.labels_root, self.fraction)
        return [r for r in train_set.index if train_set.sample_id(r) in wanted]

    def make_split(self, split: str, targets: TargetConfig, train: bool) -> Kitti360Sequences:
        if not hasattr(self, "kitti"):
            self.prepare_data()
        label_free = train and self.label_free
        depth = self.root / "bevlab" / "depth" / self.reader["depth_source"]
        return Kitti360Sequences(
            self.kitti,
            split,
            targets=targets,
            load_bev=not label_free,
            with_targets=label_free or (not train and depth.is_dir()),
            seed=self.seed,
            on_error=self.on_error,
            target_images=self.target_images,
            **self.reader,
        )


class VSSimDataModule(BEVDataModule):
    """VS-Sim (CARLA) in bevlab's layout (``bevlab.data.vssim``), the viewpoint(s) of
    ``rigs`` (bevlab's rig presets, ``dataset.world.rig``: a name or a list), or of
    ``viewpoint`` alone; the val split is the layout's val, or its test split when there
    is none."""

    viewpoints = True

    def __init__(
        self,
        root: str,
        rigs: str | list[str],
        class_names: list[str],
        tags: str = "new",
        rig_sampler: dict | None = None,
        viewpoint: str | None = None,
        **kwargs,
    ):
        super().__init__(viewpoint=viewpoint, **kwargs)
        if viewpoint is None and rig_sampler:
            raise ValueError(
                "dataset.world.rig_sampler: random rigs exist only in the synthetic world; "
                "recorded VS-Sim has its 8 viewpoints (use dataset=synthetic_vssim)"
            )
        rigs = [viewpoint] if viewpoint is not None else rigs
        rigs = [rigs] if isinstance(rigs, str) else list(rigs)
        self.root, self.tags = Path(root), tags
        self.folders = [viewpoint_name(r) for r in rigs]
        self.class_names = list(class_names)

    def make_split(self, split: str, targets: TargetConfig, train: bool) -> VSSimSequences:
        label_free = train and self.label_free
        return VSSimSequences(
            self.root,
            split,
            self.folders,
            self.class_names,
            self.grid,
            targets,
            load_bev=not label_free,
            with_targets=label_free or not train,
            tags=self.tags,
            seed=self.seed,
            on_error=self.on_error,
            target_images=self.target_images,
        )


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
