"""Jobs: a composed Hydra config built into components, fitted, evaluated and summarised.

Modules, bottom to top: ``build`` (each component from its config block), ``trainers``
(the Lightning Trainers from ``trainer.*``, ``logger``, ``callbacks``), ``checks`` (what
fails before work), ``records`` (JSON outputs, memory, the environment), ``summary`` (the
printed tables), ``evaluation`` (scoring in Lightning's predict loop), ``fit`` (one job's
skeleton), ``stages`` (recipes and their shared stages). The names below are the public
API that the entry points, the benchmarks, the report, the audit and the sweeps use.
"""

from bevlab.data.datamodule import bev_grid, build_datamodule
from bevlab.jobs.build import (
    build_density_task,
    build_eval_task,
    build_model,
    build_renderer,
    build_task,
)
from bevlab.jobs.checks import check_job
from bevlab.jobs.evaluation import (
    evaluate,
    evaluate_job,
    flat_metrics,
    label_free_baselines,
    predict,
)
from bevlab.jobs.fit import estimate_class_weights, train_stage
from bevlab.jobs.records import environment, peak_memory
from bevlab.jobs.stages import shared_stage_dir, stage_config, train
from bevlab.jobs.trainers import configure_process

__all__ = [
    "bev_grid",
    "build_datamodule",
    "build_density_task",
    "build_eval_task",
    "build_model",
    "build_renderer",
    "build_task",
    "check_job",
    "configure_process",
    "environment",
    "estimate_class_weights",
    "evaluate",
    "evaluate_job",
    "flat_metrics",
    "label_free_baselines",
    "peak_memory",
    "predict",
    "shared_stage_dir",
    "stage_config",
    "train",
    "train_stage",
]
