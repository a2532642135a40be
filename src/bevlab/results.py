"""A run's ``metrics.json`` is read back only after it is checked.

A file that exists is not yet a result: an empty ``{}``, a torn file, an IoU of 7.3 (a
percentage where a fraction belongs), a negative or NaN value, or a run that stopped
before its last step must never reach a table. ``read_metrics`` checks the schema
(``step`` and the headline key of a BEV or density-field run), the ranges (every IoU in
[0, 1], depth errors >= 0, ``delta1`` in [0, 1]), finiteness, and the step reached,
and raises ``BadMetrics`` naming the file and every problem.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

HEADLINE = ("val/mIoU", "val/depth/abs_rel")  # a BEV run's, a density field's


class BadMetrics(ValueError):
    pass


def budget_node(cfg: DictConfig) -> tuple[DictConfig, str]:
    """Where the budget of ``cfg``'s run is set, as (node, key): its last stage's own
    ``trainer.max_steps`` where the stage's overrides set one (a dotted key, or nested as
    ``++stages.<name>.trainer.max_steps=N`` writes it), else ``trainer.max_steps``."""
    stages = cfg.get("stages")
    if stages:
        last = stages[list(stages)[-1]]
        if last.get("trainer.max_steps") is not None:
            return last, "trainer.max_steps"
        if OmegaConf.select(last, "trainer.max_steps") is not None:
            return last.trainer, "max_steps"
    return cfg.trainer, "max_steps"


def final_step(cfg: DictConfig) -> int:
    """The step a finished run of ``cfg`` reached: its budget (``budget_node``)."""
    node, key = budget_node(cfg)
    return int(node[key])


def problems(data, expected_step: int | None = None) -> list[str]:
    """What is wrong with the parsed contents of a metrics.json (empty when nothing)."""
    if not isinstance(data, dict) or not data:
        return ["holds no metrics"]
    out = []
    if not any(k in data for k in HEADLINE):
        out.append(f"no {' or '.join(HEADLINE)}")
    step = data.get("step")
    if not isinstance(step, int) or isinstance(step, bool):
        out.append(f"step is {step!r}, expected an integer")
    elif expected_step is not None and step != expected_step:
        out.append(f"trained to step {step} of {expected_step}")
    for k, v in data.items():
        if isinstance(v, dict):
            continue  # e.g. class_weights
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            if v is not None:
                out.append(f"{k} is {v!r}, expected a number")
            continue
        if not math.isfinite(v):
            out.append(f"{k} is {v}")
        elif ("IoU" in k or k.endswith("delta1")) and not 0.0 <= v <= 1.0:
            out.append(f"{k} = {v} outside [0, 1]")
        elif k.split("/")[-1] in ("abs_rel", "rmse", "wall_time_s", "step", "epoch") and v < 0:
            out.append(f"{k} = {v} is negative")
    return out


def read_metrics(path: Path, expected_step: int | None = None) -> dict:
    """The checked contents of ``path``; ``BadMetrics`` naming it and its problems, or
    FileNotFoundError when there is none."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise
    except (OSError, ValueError) as e:
        raise BadMetrics(f"{path}: unreadable ({e})") from None
    found = problems(data, expected_step)
    if found:
        shown = "; ".join(found[:4]) + (f"; and {len(found) - 4} more" if len(found) > 4 else "")
        raise BadMetrics(f"{path}: {shown}")
    return data
