"""Jobs: a composed Hydra config built once into a job (``Job``: label space, datamodule,
rendering supervision, loss terms, task, baselines, Trainers), fitted, evaluated and
summarised.

Modules, bottom to top: ``build`` (each component from its config block), ``trainers``
(the Lightning Trainers from ``trainer.*``, ``logger``, ``callbacks``), ``job`` (the job
and its builder), ``checks`` (what fails before work; ``check_job`` is the build without
data), ``records`` (JSON outputs, memory, the environment), ``summary`` (the printed
tables), ``evaluation`` (scoring in Lightning's predict loop), ``fit`` (one job's
skeleton), ``stages`` (recipes and their shared stages). The names below are the public
API that the entry points, the benchmarks, the report, the audit and the sweeps use.
"""

from bevlab.jobs.checks import check_job
from bevlab.jobs.evaluation import evaluate, evaluate_job, flat_metrics, predict
from bevlab.jobs.fit import estimate_class_weights, train_stage
from bevlab.jobs.job import Job, build_job
from bevlab.jobs.records import environment, peak_memory
from bevlab.jobs.stages import (
    SHARED_MODES,
    recipe_stages,
    shared_checkpoint,
    shared_stage_dir,
    stage_config,
    train,
)
from bevlab.jobs.trainers import configure_process

__all__ = [
    "SHARED_MODES",
    "Job",
    "build_job",
    "check_job",
    "configure_process",
    "environment",
    "estimate_class_weights",
    "evaluate",
    "evaluate_job",
    "flat_metrics",
    "peak_memory",
    "predict",
    "recipe_stages",
    "shared_checkpoint",
    "shared_stage_dir",
    "stage_config",
    "train",
    "train_stage",
]
