"""The LightningDataModule of the synthetic world.

Generates the dataset on first use into the cache folder keyed by the spec hash (or reads
``root``), then serves: train (RendBEV: images + target frames, no BEV labels; supervised
and finetune: the labelled fraction with BEV labels), val and test (BEV labels for
evaluation, target frames for the rendering baselines).
"""

from __future__ import annotations

from pathlib import Path

import lightning as L
import torch
from torch.utils.data import DataLoader

from bevlab.data.sampler import EpochShuffleSampler
from bevlab.data.synthetic import SyntheticSequences, TargetConfig, label_fraction
from bevlab.world.generate import cache_root, generate
from bevlab.world.spec import DatasetSpec


def collate(samples: list[dict]) -> dict:
    """Stack tensors; ``meta`` becomes a list of dicts; skipped samples (bad files, with
    ``data.on_error=skip``) are dropped and their messages listed under ``skipped``. A
    batch of skipped samples only has ``meta == []``."""
    good = [s for s in samples if "skipped" not in s]
    out = {k: torch.stack([s[k] for s in good]) for k in (good[0] if good else {}) if k != "meta"}
    out["meta"] = [s["meta"] for s in good]
    out["skipped"] = [s["skipped"] for s in samples if "skipped" in s]
    return out


def report_skipped(messages: list[str], where: str) -> None:
    """Print the bad samples skipped in an epoch or an evaluation, each file once."""
    if messages:
        lines = "\n  ".join(sorted(set(messages)))
        print(f"{where}: skipped {len(messages)} bad sample(s) (data.on_error=skip):\n  {lines}")


class SyntheticDataModule(L.LightningDataModule):
    def __init__(
        self,
        world: dict,
        cache_dir: str,
        root: str | None = None,
        mode: str = "rendbev",
        targets: dict | None = None,
        label_fraction: float = 1.0,
        fraction_rule: str = "first",
        batch_size: int = 8,
        num_workers: int = 2,
        gen_workers: int = 2,
        seed: int = 0,
        max_val_samples: int | None = None,
        on_error: str = "stop",
    ):
        super().__init__()
        if mode not in ("rendbev", "supervised", "finetune"):
            raise ValueError(f"mode: expected rendbev, supervised or finetune, got '{mode}'")
        if batch_size < 1:
            raise ValueError(f"data.batch_size: expected >= 1, got {batch_size}")
        self.spec = DatasetSpec.from_dict(world)
        self.root = Path(root) if root else cache_root(cache_dir, self.spec)
        self.mode = mode
        self.targets = TargetConfig(**(targets or {}))
        if not 0.0 < label_fraction <= 1.0:
            raise ValueError(
                f"ablation.label_fraction: expected a value in (0, 1], got {label_fraction}"
            )
        self.fraction, self.fraction_rule = label_fraction, fraction_rule
        self.batch_size, self.num_workers, self.gen_workers = batch_size, num_workers, gen_workers
        self.seed, self.max_val_samples, self.on_error = seed, max_val_samples, on_error

    def prepare_data(self) -> None:
        generate(self.spec, self.root, workers=self.gen_workers)

    def setup(self, stage: str | None = None) -> None:
        """``fit`` (or None) builds the training set; every stage builds val and test."""
        if stage in (None, "fit"):
            rendbev = self.mode == "rendbev"
            self.train_set = SyntheticSequences(
                self.root,
                "train",
                self.targets,
                load_bev=not rendbev,
                with_targets=rendbev,
                seed=self.seed,
                on_error=self.on_error,
                load_occupancy=rendbev and self.spec.occupancy,
            )
            if not rendbev:
                self.train_set = self.train_set.select(
                    label_fraction(
                        self.train_set.index, self.fraction, self.fraction_rule, self.seed
                    )
                )
        self.val_set = self._eval_set("val")
        self.test_set = self._eval_set("test") if "test" in self.spec.splits else self.val_set

    def _eval_set(self, split: str) -> SyntheticSequences:
        ds = SyntheticSequences(
            self.root,
            split,
            TargetConfig(offsets=(0,)),
            load_bev=True,
            with_targets=True,
            on_error=self.on_error,
        )
        if self.max_val_samples and len(ds) > self.max_val_samples:
            step = len(ds) / self.max_val_samples
            ds = ds.select([ds.index[int(i * step)] for i in range(self.max_val_samples)])
        return ds

    def _loader(self, ds, shuffle: bool) -> DataLoader:
        return DataLoader(
            ds,
            batch_size=self.batch_size,
            sampler=EpochShuffleSampler(len(ds), self.seed) if shuffle else None,
            num_workers=self.num_workers,
            collate_fn=collate,
            persistent_workers=self.num_workers > 0,
            drop_last=shuffle,
        )

    def train_dataloader(self) -> DataLoader:
        return self._loader(self.train_set, True)

    def val_dataloader(self) -> DataLoader:
        return self._loader(self.val_set, False)

    def test_dataloader(self) -> DataLoader:
        return self._loader(self.test_set, False)
