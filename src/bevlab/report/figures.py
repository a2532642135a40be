"""The report's figures (PNG): mIoU vs label fraction (Fig. 3.1 style), seen / unseen
viewpoint bars (Fig. 4.7 style), and qualitative BEVs of a few val samples: RGB, ground
truth, IPM, depth unprojection, RendBEV (Fig. 3.6 style)."""

from __future__ import annotations

import io
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from bevlab import runs  # noqa: E402
from bevlab.formats.files import atomic_write_bytes  # noqa: E402
from bevlab.report.values import RowValues  # noqa: E402

Results = dict[str, list[RowValues]]


def save_figure(fig, path: Path) -> None:
    """``fig`` as a PNG at ``path``, written atomically: a full disk keeps the old figure."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    atomic_write_bytes(path, buf.getvalue())


def _means(rows: list[RowValues], method: str, source: str, groups: list[str]) -> list[float]:
    by = {r.group: r.mean for r in rows if r.method == method and r.source == source}
    return [by.get(g) if by.get(g) is not None else np.nan for g in groups]


def label_fraction_figure(res: Results, out: Path) -> Path:
    """Tables 3.6 and 3.7 as curves: from scratch vs RendBEV pretraining, bevlab (solid)
    and the thesis (dashed)."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, tid, groups, name in (
        (axes[0], "3.6", ["5", "10", "20", "40"], "nuScenes"),
        (axes[1], "3.7", ["1", "10", "50"], "KITTI-360"),
    ):
        x = [float(g) for g in groups]
        for method, colour in (("from scratch", "tab:blue"), ("RendBEV (M3D v2)", "tab:orange")):
            for source, style in (("bevlab", "-o"), ("thesis", "--x")):
                ax.plot(
                    x,
                    _means(res.get(tid, []), method, source, groups),
                    style,
                    color=colour,
                    label=f"{method} ({source})",
                )
        ax.set_xscale("log")
        ax.set_xticks(x, groups)
        ax.set_xlabel("BEV labels (%)")
        ax.set_ylabel("mIoU (%)")
        ax.set_title(f"Table {tid}: {name}")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    path = out / "label_fraction.png"
    save_figure(fig, path)
    plt.close(fig)
    return path


def _by_method(rows: list[RowValues], methods: list[str], source: str) -> list[float]:
    """The mean of each method's row of ``source`` (NaN where there is none)."""
    means = {r.method: r.mean for r in rows if r.source == source}
    return [np.nan if means.get(m) is None else means[m] for m in methods]


def viewpoint_figure(res: Results, out: Path) -> Path:
    """Seen (left) and unseen (right) viewpoints: the Default-trained model, the mixed model
    and bevlab's random-rig model (bars, bevlab), the thesis' two models (markers)."""
    seen, unseen = (
        ["Default", "Bottom", "Top-Left", "Roll"],
        ["Pitch --", "Pitch -", "Pitch +", "Pitch ++"],
    )
    models = (
        ("Default-trained", "4.2", "4.2"),
        ("mixed", "4.3", "4.4"),
        ("random rigs + gravity (bevlab)", "4.2-random", "4.2-random"),
    )
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for ax, names, title, col in (
        (axes[0], seen, "seen in mixed training", 1),
        (axes[1], unseen, "unseen", 2),
    ):
        x = np.arange(len(names))
        for k, (label, t_seen, t_unseen) in enumerate(models):
            tid = t_seen if col == 1 else t_unseen
            rows = res.get(tid, [])
            ax.bar(
                x + (k - 1) * 0.27,
                _by_method(rows, names, "bevlab"),
                0.27,
                label=f"{label}, bevlab",
            )
            if k < 2:
                ax.plot(
                    x + (k - 1) * 0.27,
                    _by_method(rows, names, "thesis"),
                    "k^v"[k],
                    label=f"{label}, thesis",
                )
        ax.set_xticks(x, names)
        ax.set_title(title)
        ax.set_ylabel("mIoU (%)")
        ax.grid(axis="y", alpha=0.3)
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    path = out / "viewpoints.png"
    save_figure(fig, path)
    plt.close(fig)
    return path


def qualitative_figure(run_dir: Path, out: Path, samples: int = 3) -> Path | None:
    """RGB / ground truth / IPM / depth unprojection / RendBEV of the first val samples,
    from the RendBEV pretraining of a fine-tuning run (``stages.json``); None when that
    run has not finished."""
    from omegaconf import OmegaConf

    from bevlab.jobs import build_job, predict
    from bevlab.visualise import bev_image

    stage_dir = runs.stage_dir(run_dir, "pretrain")
    ckpt = None if stage_dir is None else stage_dir / "checkpoints" / "last.ckpt"
    if ckpt is None or not ckpt.is_file():  # not finished, or read from its record
        return None
    cfg = OmegaConf.load(stage_dir / "config.yaml")
    job = build_job(cfg, "eval", weights=str(ckpt))
    job.datamodule.prepare_data()
    job.datamodule.setup("validate")
    C, ml = job.space.num_classes, job.space.multilabel
    (batch,), (logits,) = predict(job, "val", batches=1)
    n = min(samples, len(batch["meta"]))
    preds = {
        "IPM": logits["IPM"],
        "depth unprojection": logits["depth_unprojection"],
        "RendBEV": logits["model"],
    }
    cols = ["RGB", "ground truth", *preds]
    fig, axes = plt.subplots(n, len(cols), figsize=(2.6 * len(cols), 2.4 * n), squeeze=False)
    for i in range(n):
        valid = batch["bev_valid"][i]
        panels = [
            batch["image"][i].permute(1, 2, 0).clamp(0, 1).numpy(),
            bev_image(batch["bev_target"][i], valid, C, ml, 160),
        ]
        for p in preds.values():
            lab = (p[i] > 0) if ml else p[i].argmax(0)
            panels.append(bev_image(lab, valid, C, ml, 160))
        for ax, img, title in zip(axes[i], panels, cols):
            ax.imshow(img)
            ax.set_axis_off()
            if i == 0:
                ax.set_title(title, fontsize=9)
    fig.suptitle(
        f"{cfg.dataset.name}: val samples (ground-truth FoV and occlusion mask applied)", fontsize=9
    )
    fig.tight_layout()
    path = out / "qualitative.png"
    save_figure(fig, path)
    plt.close(fig)
    return path


def curve_file(run_dir: Path, prefix: str) -> Path | None:
    """The ``curve.json`` behind a row's numbers: a recipe stage's (``<stage>/val``, or
    the last stage for ``val``, from ``stages.json``) or the run's own."""
    dirs = runs.read_stages(run_dir)
    if dirs:
        stage = prefix.split("/")[0] if prefix.endswith("/val") else list(dirs)[-1]
        found = runs.stage_dir(run_dir, stage)
        path = None if found is None else found / "curve.json"
    else:
        path = run_dir / "curve.json"
    return path if path is not None and path.is_file() else None


def learning_curves_figure(table, jobs: dict, seeds: int, out: Path) -> Path | None:
    """The table's trained rows as learning curves: val mIoU of the curve's samples
    against training minutes, one line per seed, the whole-split result at the end as a
    dot; ``learning_curves_<table>.png``, or None when no row has a curve."""
    from bevlab.report.tables import seeded

    fig, ax = plt.subplots(figsize=(7, 4.5))
    drawn = 0
    for i, row in enumerate(r for r in table.rows if r.run is not None and not r.published):
        colour = f"C{i % 10}"
        for k in range(seeds):
            job = jobs.get(seeded(row.run, k))
            path = curve_file(job.run_dir, row.prefix) if job is not None else None
            if path is None:
                continue
            c = json.loads(path.read_text())
            pts = c["points"]
            label = f"{row.group} {row.method}".strip() if k == 0 else None
            ax.plot(
                [p["minutes"] for p in pts],
                [100 * p["mIoU"] for p in pts],
                "-",
                color=colour,
                alpha=0.8,
                label=label,
            )
            if c.get("final"):
                ax.plot(c["final"]["minutes"], 100 * c["final"]["mIoU"], "o", color=colour)
            drawn += 1
    if not drawn:
        plt.close(fig)
        return None
    ax.set_xlabel("training minutes (validation excluded)")
    ax.set_ylabel("val mIoU (%)")
    ax.set_title(f"Table {table.id}: learning curves (dots: the whole val split)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6)
    fig.tight_layout()
    path = out / f"learning_curves_{table.id.replace('.', '_')}.png"
    save_figure(fig, path)
    plt.close(fig)
    return path
