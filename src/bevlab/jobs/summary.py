"""The printed summary of a job (rank 0 alone): per-class IoU of the model and the
label-free baselines, or a density field's depth errors, read from its flat metrics."""

from __future__ import annotations

from lightning.pytorch.utilities import rank_zero_only
from rich.console import Console
from rich.table import Table

DEPTH_KEYS = ("abs_rel", "rmse", "delta1")


def method_columns(metrics: dict, prefix: str) -> dict[str, str]:
    """Column title -> metrics prefix: the model's ``prefix`` (if scored), then each
    baseline's ``baseline/<name>``."""
    cols = {"model": prefix} if f"{prefix}/mIoU" in metrics else {}
    for key in metrics:
        if key.startswith("baseline/") and key.endswith("/mIoU"):
            name = key.removeprefix("baseline/").removesuffix("/mIoU")
            cols[name] = f"baseline/{name}"
    return cols


@rank_zero_only
def print_iou_table(
    metrics: dict, class_names: list[str], prefix: str, title: str, model_name: str = "model"
) -> None:
    """Per-class IoU, mean and object mean of each method in ``metrics`` (``flat_metrics``'
    keys under ``prefix`` and ``baseline/<name>``)."""
    cols = method_columns(metrics, prefix)
    table = Table(title=title)
    table.add_column("class")
    for name in cols:
        table.add_column(model_name if name == "model" else name, justify="right")
    for c in class_names:
        table.add_row(c, *[f"{metrics[f'{p}/IoU/{c}']:.3f}" for p in cols.values()])
    table.add_row("[bold]mean", *[f"[bold]{metrics[f'{p}/mIoU']:.3f}" for p in cols.values()])
    table.add_row("objects", *[f"{metrics[f'{p}/mIoU_objects']:.3f}" for p in cols.values()])
    Console().print(table)


@rank_zero_only
def print_depth_table(metrics: dict, title: str) -> None:
    """A density field's val depth errors (``val/depth/<abs_rel | rmse | delta1>``)."""
    table = Table(title=title)
    for k in DEPTH_KEYS:
        table.add_column(k, justify="right")
    table.add_row(*[f"{metrics.get(f'val/depth/{k}', float('nan')):.3f}" for k in DEPTH_KEYS])
    Console().print(table)
