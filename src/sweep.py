"""Optuna sweeps: ``python src/sweep.py sweep=<name> [spec key=value] [training overrides]``.

``sweeps/<name>.yaml`` is the study spec (see ``bevlab.sweep.spec``). Workers started with
the same command and storage share the study; rerunning resumes it. ``report=true``
writes the trial table and plots into ``outputs/sweep/<study>/report/`` instead of running.
"""

import sys
from pathlib import Path

from bevlab.sweep.spec import SpecError, load_spec
from bevlab.sweep.storage import StorageError

SWEEPS_DIR = Path(__file__).resolve().parents[1] / "sweeps"


def main(argv: list[str]) -> int:
    try:
        spec, report = load_spec(argv, SWEEPS_DIR)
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
        print(f"sweep: {e}", file=sys.stderr)  # a bad storage, a read-only output folder
        return 2


def sweep(spec, report: bool) -> int:
    from bevlab.sweep.driver import load_study, run_sweep, summary
    from bevlab.sweep.report import write_report

    study = load_study(spec, create=False) if report else run_sweep(spec)
    out = write_report(study, spec)
    print(f"{summary(study)}; report in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
