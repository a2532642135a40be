"""Sweep results: one row per trial (parameters, state, objective and metrics) as CSV and
Markdown, and Optuna's matplotlib plots as PNG (history, metric vs parameter, importance
or Pareto front). Written into ``<study dir>/report/``, each file atomically."""

from __future__ import annotations

import csv
import io
import warnings
from pathlib import Path

import optuna
from optuna.trial import TrialState

from bevlab.formats.files import atomic_write_bytes
from bevlab.sweep.spec import SweepSpec

SHOWN_METRICS = ("val/mIoU", "val/mIoU_objects", "time/step")


def trial_rows(study: optuna.Study, spec: SweepSpec) -> tuple[list[str], list[dict]]:
    params = [p.name for p in spec.params]
    objs = [o.metric for o in spec.objectives]
    extra = [m for m in SHOWN_METRICS if m not in objs]
    cols = ["trial", *params, "state", *objs, *extra, "duration_s", "note", "run_dir"]
    rows = []
    trials = study.get_trials(deepcopy=False)
    retried_as = {t.user_attrs["retry_of"]: t.number for t in trials if "retry_of" in t.user_attrs}
    for t in trials:
        if "over_budget" in t.user_attrs:
            continue
        m = t.user_attrs.get("metrics", {})
        note = t.user_attrs.get("error", "")
        if t.number in retried_as:
            note = f"requeued as trial {retried_as[t.number]} {note}"
        if "retry_of" in t.user_attrs:
            note = f"retry of {t.user_attrs['retry_of']} ({t.user_attrs.get('retry_reason', '')}) {note}"
        if t.state == TrialState.PRUNED and t.intermediate_values:
            step = max(t.intermediate_values)
            note = f"pruned at step {step} ({t.intermediate_values[step]:.4f}) {note}"
        dur = t.duration.total_seconds() if t.duration else None
        row = {"trial": t.number, "state": t.state.name.lower(), "note": note.strip()}
        row.update({p: t.params.get(p, "") for p in params})
        row.update({k: m.get(k, "") for k in objs + extra})
        row.update(
            {"duration_s": round(dur, 1) if dur else "", "run_dir": t.user_attrs.get("run_dir", "")}
        )
        rows.append(row)
    return cols, rows


def _fmt(v) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def markdown(study: optuna.Study, spec: SweepSpec, cols: list[str], rows: list[dict]) -> str:
    shown = [c for c in cols if c != "run_dir"]
    lines = [
        f"# Sweep `{spec.name}` (study `{study.study_name}`)",
        "",
        "objective: "
        + ", ".join(f"{o.direction} `{o.metric}`" for o in spec.objectives)
        + f"; sampler {spec.sampler['name']}, pruner {spec.pruner['name']}",
        f"base: {' '.join(([f'+experiment={spec.experiment}'] if spec.experiment else []) + spec.overrides) or '(defaults)'}",
        "",
        "| " + " | ".join(shown) + " |",
        "|" + "---|" * len(shown),
    ]
    lines += ["| " + " | ".join(_fmt(r[c]) for c in shown) + " |" for r in rows]
    done = [t for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))]
    if done and not spec.multi_objective:
        best = study.best_trial
        lines += ["", f"best: trial {best.number} {best.params} -> {best.value:.4f}"]
    return "\n".join(lines) + "\n"


def _save(fig_or_ax, path: Path) -> None:
    import matplotlib.pyplot as plt

    fig = fig_or_ax.figure if hasattr(fig_or_ax, "figure") else fig_or_ax
    if hasattr(fig, "flat"):  # an array of axes
        fig = fig.flat[0].figure
    buf = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


def plots(study: optuna.Study, spec: SweepSpec, out: Path) -> list[Path]:
    """PNG plots; each needs enough finished trials (skipped otherwise)."""
    import matplotlib

    matplotlib.use("Agg")
    from optuna.visualization import matplotlib as ovm

    done = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    written = []
    target_name = spec.objectives[0].metric
    jobs = []
    if spec.multi_objective:
        names = [o.metric for o in spec.objectives]
        jobs.append(("pareto_front", lambda: ovm.plot_pareto_front(study, target_names=names)))
        target = {"target": lambda t: t.values[0], "target_name": target_name}
    else:
        target = {"target_name": target_name}
        jobs.append(("history", lambda: ovm.plot_optimization_history(study, **target)))
    jobs.append(("metric_vs_param", lambda: ovm.plot_slice(study, **target)))
    if not spec.is_grid and len(spec.params) > 1:
        # PED-ANOVA: Optuna's own evaluator (fANOVA, the default, needs scikit-learn)
        evaluator = optuna.importance.PedAnovaImportanceEvaluator()
        jobs.append(
            ("importance", lambda: ovm.plot_param_importances(study, evaluator=evaluator, **target))
        )
    if len(done) < (1 if spec.is_grid else 2):
        return written
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        for name, make in jobs:
            path = out / f"{name}.png"
            _save(make(), path)
            written.append(path)
    return written


def write_report(study: optuna.Study, spec: SweepSpec) -> Path:
    out = spec.study_dir / "report"
    out.mkdir(parents=True, exist_ok=True)
    cols, rows = trial_rows(study, spec)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols)
    w.writeheader()
    w.writerows(rows)
    atomic_write_bytes(out / "trials.csv", buf.getvalue().encode())
    atomic_write_bytes(out / "trials.md", markdown(study, spec, cols, rows).encode())
    plots(study, spec, out)
    return out
