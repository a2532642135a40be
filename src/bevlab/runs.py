"""The run store: one directory per run key, shared by ``bevlab-train``, the report, the
sweeps and the recipes' shared stages, and the runs' records exported into the repository.

Layout: ``<paths.output_dir>/runs/<run key>/`` (``config.yaml``, ``metrics.json``,
``counts.json``, ``curve.json``, ``checkpoints/``, logs, ``.lock``), the run key being
``config.config_hash`` of the resolved config (the experiment's name, paths and
speed-only keys left out, ``results_version`` in). A recipe's own stages train in
``<run key>/<stage>/``; a stage that recipes share (a RendBEV pretraining, a density
field) is a run of its own key, so a recipe's pretraining and the same RendBEV run
trained by ``bevlab-train`` are one run. ``stages.json`` names each stage's directory
relative to the store (``<key>`` or ``<key>/<stage>``).

A record is a finished run's small files (``RECORD_FILES``) copied to
``<records>/<run key>/`` (the report's: ``reports/runs/``, committed), with its shared
stages' records beside it: a fresh clone reads every table from them without training.
"""

from __future__ import annotations

import contextlib
import json
import logging
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from bevlab.config import check_same_run, config_hash
from bevlab.formats.files import atomic_write_bytes
from bevlab.results import BadMetrics, final_step, read_metrics
from bevlab.run_lock import hold_run_dir, is_secondary_rank

log = logging.getLogger(__name__)

RECORDS = Path("reports") / "runs"  # the exported records, committed (relative to the checkout)

RECORD_FILES = (
    "config.yaml",
    "metrics.json",
    "counts.json",
    "curve.json",
    "class_weights.json",
    "stages.json",
    "report_run.json",
)


def store_root(cfg: DictConfig) -> Path:
    """The store of ``cfg``'s runs: ``<paths.output_dir>/runs``."""
    return Path(cfg.paths.output_dir) / "runs"


@dataclass(frozen=True)
class Run:
    """One run of the store: ``cfg`` (resolved or not), its directory ``path`` (by default
    ``<store>/<run key>``) and, when given, the ``records`` folder where its exported
    record is looked for."""

    cfg: DictConfig
    path: Path
    records: Path | None = None

    @classmethod
    def of(cls, cfg: DictConfig, records: Path | None = None) -> Run:
        return cls(cfg, store_root(cfg) / config_hash(cfg), records)

    @classmethod
    def at(cls, path: Path) -> Run:
        """The run trained in ``path``, with the config it saved (ValueError naming the
        file if that is not a mapping)."""
        cfg = OmegaConf.load(Path(path) / "config.yaml")
        if not isinstance(cfg, DictConfig):
            raise ValueError(f"{path}/config.yaml: expected a mapping (a run's resolved config)")
        return cls(cfg, Path(path))

    @property
    def key(self) -> str:
        return config_hash(self.cfg)

    @property
    def record(self) -> Path | None:
        return None if self.records is None else Path(self.records) / self.path.name

    @contextlib.contextmanager
    def claim(self, wait: bool = False) -> Iterator[None]:
        """Hold the run's lock (``bevlab.run_lock``; ``wait``: for a stage that recipes
        share), refuse a directory that holds another configuration, save
        ``config.yaml``."""
        with hold_run_dir(self.path, wait=wait):
            self.save_config()
            yield

    def save_config(self) -> None:
        """``config.yaml`` (resolved), after checking that the directory holds no run of
        another configuration (``config.check_same_run``)."""
        saved = self.path / "config.yaml"
        check_same_run(self.cfg, saved)
        self.path.mkdir(parents=True, exist_ok=True)
        if not is_secondary_rank():
            yaml = OmegaConf.to_yaml(self.cfg, resolve=True)
            atomic_write_bytes(saved, yaml.encode())

    def problem(self, where: Path | None = None) -> str | None:
        """Why the run (in ``where``, default its directory) has no result: "missing", or
        its ``metrics.json`` and what is wrong with it (``results.read_metrics`` at the
        run's last step); None when it has one."""
        path = (where or self.path) / "metrics.json"
        if not path.is_file():
            return "missing"
        try:
            read_metrics(path, final_step(self.cfg))
        except FileNotFoundError:  # removed meanwhile
            return "missing"
        except BadMetrics as e:
            return str(e)
        return None

    def finished_dir(self) -> Path | None:
        """Where the run's checked result is: its directory, else its exported record;
        None when neither holds one."""
        for where in (self.path, self.record):
            if where is not None and self.problem(where) is None:
                if where == self.record:
                    check_same_run(self.cfg, where / "config.yaml")
                return where
        return None

    def metrics(self) -> dict | None:
        """The checked ``metrics.json`` of ``finished_dir()``, or None."""
        where = self.finished_dir()
        return None if where is None else read_metrics(where / "metrics.json")

    def _other_record_in(self, out: Path) -> bool:
        """Whether ``out`` holds a record with a result of its own, other than this run's
        (a committed record is not replaced by a retrained or resumed copy of the run)."""
        if out.resolve() == self.path.resolve() or self.problem(out) is not None:
            return False
        return _scores(out / "metrics.json") != _scores(self.path / "metrics.json")

    def export(self, records: Path | None = None) -> Path:
        """Copy the finished run's ``RECORD_FILES`` (and its own stages') to
        ``<records>/<run key>/``, and export the shared stages it names in
        ``stages.json``; returns the record's folder. A record there with another result
        is kept (a warning names it); one without a result is replaced."""
        records = records or self.records
        if records is None:
            raise ValueError(f"{self.path}: not exported, no records folder given")
        problem = self.problem()
        if problem is not None:
            raise ValueError(f"{self.path}: not exported, the run has no result ({problem})")
        out = records / self.path.name
        kept = self._other_record_in(out)
        if kept:
            log.warning(
                "%s: record kept, its result differs from %s's (remove the folder to replace it)",
                out,
                self.path,
            )
        else:
            _copy_records(self.path, out)
        for name, rel in read_stages(self.path).items():
            src = self.path.parent / rel
            if rel.startswith(f"{self.path.name}/"):
                if not kept:
                    _copy_records(src, records / rel)
            elif (src / "config.yaml").is_file() and src.parent == self.path.parent:
                Run.at(src).export(records)
            else:
                log.warning(
                    "%s: stage %s trained outside the store (%s): not exported", out, name, rel
                )
        return out


def read_stages(run_dir: Path) -> dict[str, str]:
    """``stages.json`` of a recipe's run: each stage's directory relative to the store
    (``{}`` for a run of one stage)."""
    f = Path(run_dir) / "stages.json"
    return json.loads(f.read_text()) if f.is_file() else {}


def stage_dir(run_dir: Path, stage: str) -> Path | None:
    """The directory where a recipe's ``stage`` trained, beside ``run_dir`` in its store
    (or its records), or None."""
    rel = read_stages(run_dir).get(stage)
    return None if rel is None else Path(run_dir).parent / rel


def _scores(metrics_file: Path) -> dict:
    """The IoU entries of a checked ``metrics.json`` (its result, without wall time or
    machine)."""
    return {k: v for k, v in read_metrics(metrics_file).items() if "IoU" in k}


def _copy_records(src: Path, dst: Path) -> None:
    dst.mkdir(parents=True, exist_ok=True)
    for name in RECORD_FILES:
        if (src / name).is_file():
            atomic_write_bytes(dst / name, (src / name).read_bytes())


def main(argv: list[str] | None = None) -> int:
    """``python -m bevlab.runs export <run directory>... [--to reports/runs]``: export
    finished runs' records (e.g. a ``bevlab-train`` run's) for the report to reuse."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m bevlab.runs", description=main.__doc__)
    ap.add_argument("command", choices=["export"])
    ap.add_argument("runs", nargs="+", type=Path, help="run directories (<outputs>/runs/<key>)")
    ap.add_argument("--to", type=Path, default=RECORDS, help="the records folder")
    args = ap.parse_args(argv)
    for path in args.runs:
        if not (path / "config.yaml").is_file():
            print(
                f"python -m bevlab.runs: {path}: no config.yaml (not a run directory)",
                file=sys.stderr,
            )
            return 2
        try:
            out = Run.at(path).export(args.to)
        except ValueError as e:
            print(f"python -m bevlab.runs: {e}", file=sys.stderr)
            return 2
        print(f"exported {path} -> {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
