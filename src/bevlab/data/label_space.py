"""LabelSpace: what a job's BEV labels are, built once from the dataset config and handed to
every component that needs it (network, renderer, losses, baselines, metrics, summaries)."""

from __future__ import annotations

from dataclasses import dataclass

from omegaconf import DictConfig

from bevlab.geometry import BEVGrid


@dataclass(frozen=True)
class LabelSpace:
    """The BEV grid (metres in the BEV frame), the C class names in channel order, the
    object classes among them (``mIoU_objects``; the rest is layout) and the label kind:
    multilabel (C bool channels a cell) or multiclass (one id a cell, 255 ignored)."""

    grid: BEVGrid
    class_names: tuple[str, ...]
    object_classes: tuple[str, ...]
    multilabel: bool

    def __post_init__(self) -> None:
        unknown = [c for c in self.object_classes if c not in self.class_names]
        if unknown:
            raise ValueError(
                f"dataset.object_classes: unknown class '{unknown[0]}'; expected one of "
                f"{list(self.class_names)}"
            )

    @classmethod
    def of(cls, dataset: DictConfig) -> LabelSpace:
        """The label space of a dataset config (``dataset.grid``, ``class_names``,
        ``object_classes``, ``multilabel``)."""
        g = dataset.grid
        return cls(
            grid=BEVGrid(x=g.x, y=g.y, resolution=g.resolution, z=g.z),
            class_names=tuple(dataset.class_names),
            object_classes=tuple(dataset.get("object_classes") or ()),
            multilabel=bool(dataset.multilabel),
        )

    @property
    def num_classes(self) -> int:
        return len(self.class_names)

    @property
    def objects(self) -> list[int]:
        """The channels of the object classes."""
        return [self.class_names.index(c) for c in self.object_classes]

    @property
    def layout(self) -> list[int]:
        """The channels of the other (layout) classes."""
        return [i for i in range(self.num_classes) if i not in self.objects]
