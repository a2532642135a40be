"""Optuna sweeps: ``bevlab-sweep sweep=<name> [spec key=value] [training overrides]`` (or
``python src/sweep.py ...``).

``bevlab/sweep/specs/<name>.yaml`` is the study spec (see ``bevlab.sweep.spec``; a path to
a YAML file works too). Workers started with the same command and storage share the
study; rerunning resumes it. ``report=true`` writes the trial table and plots into
``outputs/sweep/<study>/report/`` instead of running.
"""

import sys

from bevlab.cli import log_to_stdout
from bevlab.sweep.spec import SPECS_DIR, SpecError, load_spec
from bevlab.sweep.storage import StorageError


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    log_to_stdout()
    try:
        spec, report = load_spec(argv, SPECS_DIR)
    except SpecError as e:
        print(f"sweep: {e}", file=sys.stderr)
        return 2
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        return sweep(spec, report)
    except KeyboardInterrupt:
        print("sweep: interrupted; rerun the same command to resume", file=sys.stderr)
        return 130
    except (ValueError, OSError, StorageError) as e:
        # a bad storage, a read-only output folder, trials whose config is refused
        print(f"sweep: {e}", file=sys.stderr)
        return 2


def sweep(spec, report: bool) -> int:
    from bevlab.sweep.driver import load_study, run_sweep, summary
    from bevlab.sweep.report import write_report

    study = load_study(spec, create=False) if report else run_sweep(spec)
    out = write_report(study, spec)
    print(f"{summary(study)}; report in {out}")
    failed = [t for t in study.trials if t.state.name == "FAIL"]
    if study.trials and len(failed) == len(study.trials):  # nothing was measured
        first = failed[0].user_attrs.get("error", "no error recorded")
        print(f"sweep: every trial failed ({len(failed)}); the first: {first}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
