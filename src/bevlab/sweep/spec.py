"""Sweep specifications: ``bevlab/sweep/specs/<name>.yaml``, parsed and checked before any work.

A spec names the base training job (``experiment`` and ``overrides``), the search space
(``params``: each key is a Hydra override key such as ``optim.optimizer.lr`` or a config group such as
``ablation/offsets``), the ``objective`` (one or more ``{metric, direction}``), the
``sampler`` and ``pruner``, the trial budget and the storage. Command-line arguments
``key=value`` set spec keys; any other ``key=value`` is a training override added to every
trial (e.g. ``profile=smoke``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import optuna
from omegaconf import OmegaConf

# the sweeps bevlab ships (sweep=<name>); sweep=<path.yaml> reads any other file
SPECS_DIR = Path(__file__).resolve().parent / "specs"
SPEC_KEYS = {
    "sweep",
    "study_name",
    "experiment",
    "overrides",
    "params",
    "objective",
    "sampler",
    "pruner",
    "n_trials",
    "storage",
    "heartbeat_interval",
    "runner",
    "report",
    "output_dir",
}
PARAM_TYPES = ("categorical", "int", "float")
SAMPLERS = ("grid", "tpe", "random", "nsga2")
TRAIN_RUNNER = "bevlab.sweep.trial:train_trial"  # a trial is a bevlab training
PRUNERS = ("none", "median", "successive_halving", "hyperband")


class SpecError(ValueError):
    """A sweep spec or a command-line argument with an impossible value."""


class WorkerGridSampler(optuna.samplers.GridSampler):
    """A GridSampler that leaves stopping to the sweep worker (which counts the budget).

    Optuna's ``after_trial`` stops the study when the grid is exhausted, which fails
    outside ``optimize`` and on a requeued trial (it has fixed parameters, no grid id)."""

    def after_trial(self, study, trial, state, values) -> None:
        pass


@dataclass(frozen=True)
class Param:
    """One dimension of the search space; ``name`` is the Hydra override key."""

    name: str
    type: str
    choices: tuple = ()
    low: float | None = None
    high: float | None = None
    log: bool = False
    step: float | None = None

    def suggest(self, trial: optuna.Trial) -> Any:
        if self.type == "categorical":
            return trial.suggest_categorical(self.name, list(self.choices))
        if self.type == "int":
            return trial.suggest_int(
                self.name, int(self.low), int(self.high), step=int(self.step or 1), log=self.log
            )
        return trial.suggest_float(self.name, self.low, self.high, step=self.step, log=self.log)

    def grid_values(self) -> list:
        if self.type == "categorical":
            return list(self.choices)
        if self.type == "int":
            return list(range(int(self.low), int(self.high) + 1, int(self.step or 1)))
        if self.step is None:
            raise SpecError(
                f"params.{self.name}: a float parameter needs 'step' (or 'choices') "
                f"for sampler 'grid'"
            )
        n = int(math.floor((self.high - self.low) / self.step + 1e-9)) + 1
        return [self.low + i * self.step for i in range(n)]


@dataclass(frozen=True)
class Objective:
    metric: str
    direction: str  # maximize | minimize


@dataclass
class SweepSpec:
    name: str
    study_name: str
    params: list[Param]
    objectives: list[Objective]
    experiment: str | None = None
    overrides: list[str] = field(default_factory=list)
    sampler: dict = field(default_factory=lambda: {"name": "tpe"})
    pruner: dict = field(default_factory=lambda: {"name": "none"})
    n_trials: int | None = None
    storage: str | None = None
    heartbeat_interval: float = 30.0
    runner: str = "bevlab.sweep.trial:train_trial"
    output_dir: Path = Path("outputs")

    @property
    def is_grid(self) -> bool:
        return self.sampler["name"] == "grid"

    @property
    def multi_objective(self) -> bool:
        return len(self.objectives) > 1

    @property
    def study_dir(self) -> Path:
        return self.output_dir / "sweep" / self.study_name

    def grid(self) -> dict[str, list]:
        return {p.name: p.grid_values() for p in self.params}

    def budget(self) -> int:
        """Trials to run: the grid size for grids (at most ``n_trials`` if given)."""
        if self.is_grid:
            size = math.prod(len(v) for v in self.grid().values())
            return min(size, self.n_trials) if self.n_trials else size
        return self.n_trials

    def build_sampler(self) -> optuna.samplers.BaseSampler:
        kw = {k: v for k, v in self.sampler.items() if k != "name"}
        name = self.sampler["name"]
        if name == "grid":
            kw.setdefault("seed", 0)  # Optuna shuffles the grid: a fixed, reproducible order
            return WorkerGridSampler(self.grid(), **kw)
        cls = {
            "tpe": optuna.samplers.TPESampler,
            "random": optuna.samplers.RandomSampler,
            "nsga2": optuna.samplers.NSGAIISampler,
        }[name]
        return cls(**kw)

    def build_pruner(self) -> optuna.pruners.BasePruner:
        kw = {k: v for k, v in self.pruner.items() if k != "name"}
        cls = {
            "none": optuna.pruners.NopPruner,
            "median": optuna.pruners.MedianPruner,
            "successive_halving": optuna.pruners.SuccessiveHalvingPruner,
            "hyperband": optuna.pruners.HyperbandPruner,
        }[self.pruner["name"]]
        return cls(**kw)


def format_value(value: Any) -> str:
    """A parameter value as Hydra override text."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _param(name: str, node: dict) -> Param:
    where = f"params.{name}"
    if not isinstance(node, dict):
        raise SpecError(f"{where}: expected a mapping with 'type', got {node!r}")
    kind = node.get("type", "categorical" if "choices" in node else None)
    if kind not in PARAM_TYPES:
        raise SpecError(f"{where}.type: expected one of {PARAM_TYPES}, got {kind!r}")
    if kind == "categorical":
        choices = node.get("choices")
        if not choices or len(set(map(str, choices))) != len(choices):
            raise SpecError(f"{where}.choices: expected a non-empty list without duplicates")
        for c in choices:
            if not isinstance(c, (str, int, float, bool)) and c is not None:
                raise SpecError(
                    f"{where}.choices: {c!r} is not a scalar; use a config group "
                    f"(e.g. ablation/offsets) for structured values"
                )
        return Param(name, kind, tuple(choices))
    low, high = node.get("low"), node.get("high")
    if low is None or high is None or not low < high:
        raise SpecError(f"{where}: expected low < high, got low={low!r} high={high!r}")
    log = bool(node.get("log", False))
    if log and low <= 0:
        raise SpecError(f"{where}.low: a log-scale parameter needs low > 0, got {low}")
    step = node.get("step")
    if step is not None and step <= 0:
        raise SpecError(f"{where}.step: expected > 0, got {step}")
    return Param(name, kind, (), float(low), float(high), log, step)


def load_spec(args: list[str], sweeps_dir: Path) -> tuple[SweepSpec, bool]:
    """Parse ``sweep=<name or path.yaml> [spec key=value ...] [training override ...]``; returns the
    checked spec and whether a report (instead of a run) was asked for."""
    spec_args, train_args = [], []
    for a in args:
        if "=" not in a:
            raise SpecError(f"argument '{a}': expected key=value")
        key = a.split("=", 1)[0].lstrip("+~").split(".")[0]
        (spec_args if key in SPEC_KEYS else train_args).append(a)
    cli = OmegaConf.from_dotlist(spec_args)
    name = cli.get("sweep")
    if not name:
        available = sorted(p.stem for p in sweeps_dir.glob("*.yaml"))
        raise SpecError(f"give sweep=<name>; available in {sweeps_dir}: {available}")
    path = Path(name) if str(name).endswith(".yaml") else sweeps_dir / f"{name}.yaml"
    name = path.stem
    if not path.is_file():
        available = sorted(p.stem for p in sweeps_dir.glob("*.yaml"))
        raise SpecError(f"sweep={name}: no file {path}; available: {available}")
    node = OmegaConf.merge(OmegaConf.load(path), cli)
    for a in spec_args:  # a whole mapping given (params={...}) replaces the file's
        key = a.split("=", 1)[0]
        if "." not in key and OmegaConf.is_dict(cli.get(key)):
            node[key] = cli[key]
    raw = OmegaConf.to_container(node, resolve=False)  # ${...} is for the trial configs
    unknown = set(raw) - SPEC_KEYS
    if unknown:
        raise SpecError(
            f"{path}: unknown keys {sorted(unknown)}; expected some of {sorted(SPEC_KEYS)}"
        )
    params = [_param(k, v) for k, v in (raw.get("params") or {}).items()]
    if not params:
        raise SpecError(f"{path}: 'params' is empty: a sweep needs at least one parameter")
    objs = raw.get("objective")
    objs = [objs] if isinstance(objs, dict) else objs
    if not objs:
        raise SpecError(
            f"{path}: 'objective' missing: expected {{metric: val/mIoU, direction: maximize}}"
        )
    objectives = []
    for i, o in enumerate(objs):
        if o.get("direction") not in ("maximize", "minimize") or not o.get("metric"):
            raise SpecError(
                f"{path}: objective[{i}]: expected a metric and direction maximize|minimize, got {o}"
            )
        objectives.append(Objective(o["metric"], o["direction"]))
    sampler = raw.get("sampler") or {"name": "tpe"}
    pruner = raw.get("pruner") or {"name": "none"}
    if sampler.get("name") not in SAMPLERS:
        raise SpecError(
            f"{path}: sampler.name: expected one of {SAMPLERS}, got {sampler.get('name')!r}"
        )
    if pruner.get("name") not in PRUNERS:
        raise SpecError(
            f"{path}: pruner.name: expected one of {PRUNERS}, got {pruner.get('name')!r}"
        )
    if len(objectives) > 1 and pruner["name"] != "none":
        raise SpecError(
            f"{path}: pruner: Optuna cannot prune multi-objective studies; use name: none"
        )
    n_trials = raw.get("n_trials")
    if n_trials is not None and (not isinstance(n_trials, int) or n_trials < 1):
        raise SpecError(f"{path}: n_trials: expected a positive integer, got {n_trials!r}")
    if n_trials is None and sampler["name"] != "grid":
        raise SpecError(f"{path}: n_trials: required for sampler '{sampler['name']}'")
    hb = float(raw.get("heartbeat_interval", 30.0))
    if hb <= 0:
        raise SpecError(f"{path}: heartbeat_interval: expected > 0 seconds, got {hb}")
    overrides = list(raw.get("overrides") or []) + train_args
    spec = SweepSpec(
        name=name,
        study_name=raw.get("study_name") or name,
        params=params,
        objectives=objectives,
        experiment=raw.get("experiment"),
        overrides=overrides,
        sampler=sampler,
        pruner=pruner,
        n_trials=n_trials,
        storage=raw.get("storage"),
        heartbeat_interval=hb,
        runner=raw.get("runner") or TRAIN_RUNNER,
        output_dir=Path(raw.get("output_dir") or "outputs"),
    )
    if spec.is_grid:
        spec.grid()  # every parameter must enumerate
    return spec, bool(raw.get("report", False))
