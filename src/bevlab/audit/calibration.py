"""``python -m bevlab.audit.calibration [overrides]`` (``make calibrate ARGS=...``): the
non-learned baselines on a synthetic world beside the thesis' numbers, a held-out check.

IPM and depth unprojection need no training, so they check the world without any learned
method being run on it: per class, on the whole ``calibration.split``, with the 90 %
interval of a bootstrap over its sequences, beside Table 3.1 (nuScenes-like scheme) or
3.2 (KITTI-360-like); a thesis value outside the interval is marked. World v3's errors
are set from published facts, never toward these numbers: the check reports whether each
baseline's mean is within ``MEAN_POINTS`` of the thesis' and its layout mean, object mean
and car IoU within ``GROUP_RELATIVE`` (``targets``). Also: the valid true cells of each
class (``report.stats.MIN_CELLS`` are needed to score one), the moving shares and the
class mix of the split's towns beside nuScenes', and what the emulated labellers deliver
(``bevlab.audit.labeller``: PV pseudolabel IoU, depth AbsRel / delta1 by distance band).
Writes ``reports/calibration/<name>/calibration.md`` and ``.json``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from bevlab.audit.labeller import depth_quality, pv_quality, render_frames
from bevlab.cli import user_errors_in_one_line
from bevlab.config import compose_config
from bevlab.world.mix import NUSCENES_COUNTS, per_car

# nuScenes v1.0-mini's attribute annotations (the devkit tutorial's list_attributes()):
# vehicle.moving 2715, parked 4674, stopped 1545; pedestrian.moving 3875, standing 1029,
# sitting_lying_down 111
NUSCENES_MOVING = {
    "vehicles": 2715 / (2715 + 4674 + 1545),
    "pedestrians": 3875 / (3875 + 1029 + 111),
}
VEHICLES = ("car", "truck", "bus", "trailer", "construction_vehicle", "motorcycle", "bicycle")
MEAN_POINTS = 1.5  # |bevlab mean - thesis mean| in IoU points
GROUP_RELATIVE = 0.30  # |bevlab - thesis| / thesis for the layout and object means and car
LABELLER_TOWNS = 4  # towns of the split whose first sequence the labeller check renders
TABLE_OF_SCHEME = {"nuscenes": "3.1", "kitti360": "3.2"}
METHODS = {"IPM": "IPM", "Depth Unproj.": "depth_unprojection"}  # thesis row -> bevlab


def sequence_iou(counts: dict, ids: list[str]):
    """Per-class IoU (%) of one run's per-sequence counts ``{seq_id: (3, C)}`` summed over
    ``ids``: the point (C,) and its bootstrap replicates (R, C) over those sequences (the
    same draws for the same ids, so two runs on them are paired)."""
    import numpy as np

    from bevlab.report.stats import iou, iou_replicates, sequence_draws

    c = np.stack([np.asarray(counts[k], dtype=float) for k in ids])  # (n, 3, C)
    draws = sequence_draws(ids)
    reps = iou_replicates([c], draws, np.zeros((len(draws), 1), dtype=int))
    return 100 * iou(c.sum(0)), 100 * reps


def _estimates(seqs, names: list[str], columns) -> dict:
    """Per-class IoU (%) of the table's columns, their mean and group means, each an
    ``Estimate`` over a bootstrap of the split's sequences."""
    import numpy as np

    from bevlab.report.stats import Estimate
    from bevlab.report.tables import OBJECTS

    point, reps = sequence_iou(seqs.counts, sorted(seqs.counts))
    per = {h: Estimate(float(point[names.index(c)]), reps[:, names.index(c)])
           for h, c in columns}  # fmt: skip

    def avg(heads):
        return sum((per[h] for h in heads), Estimate(0.0, np.zeros(len(reps)))) * (1.0 / len(heads))

    heads = [h for h, _ in columns]
    return {
        "classes": per,
        "mean": avg(heads),
        "layout": avg([h for h, c in columns if c not in OBJECTS]),
        "objects": avg([h for h, c in columns if c in OBJECTS]),
    }


def _group_means(columns, values: list[float]) -> tuple[float, float]:
    from bevlab.report.tables import OBJECTS

    lay = [v for (_, c), v in zip(columns, values) if c not in OBJECTS]
    obj = [v for (_, c), v in zip(columns, values) if c in OBJECTS]
    return sum(lay) / len(lay), sum(obj) / len(obj)


def town_statistics(spec, split: str) -> tuple[dict[str, float], dict[str, float]]:
    """Over the towns of a split: the share of vehicle and pedestrian instances that move
    (agents with a speed vs parked boxes and standing agents), and the instances of each
    object class per car (parked boxes, roadworks and agents)."""
    import torch

    from bevlab.world.materials import OBJECTS, M
    from bevlab.world.town import Town

    veh = torch.tensor([M[c] for c in VEHICLES])
    moving_counts = {"vehicles": [0, 0], "pedestrians": [0, 0]}  # moving, all
    class_counts = dict.fromkeys(OBJECTS, 0)
    for town_index in range(spec.splits[split].towns):
        town = Town.generate(spec.town_seed(split, town_index), spec.world)
        a = town.agents
        moving = a.speed != 0
        for kind, sel in (("vehicles", torch.isin(a.material, veh)),
                          ("pedestrians", a.material == M["pedestrian"])):  # fmt: skip
            moving_counts[kind][0] += int((sel & moving).sum())
            moving_counts[kind][1] += int(sel.sum())
        moving_counts["vehicles"][1] += int(torch.isin(town.box_material, veh).sum())
        for c in OBJECTS:
            class_counts[c] += int((town.box_material == M[c]).sum() + (a.material == M[c]).sum())
    shares = {k: m / n if n else float("nan") for k, (m, n) in moving_counts.items()}
    return shares, {c: n / max(class_counts["car"], 1) for c, n in class_counts.items()}


def calibrate(cfg) -> dict:
    """The baselines of ``cfg``'s synthetic world on ``calibration.split`` against the
    thesis' table of its scheme (see the module docstring)."""
    from omegaconf import OmegaConf, open_dict

    from bevlab.jobs import build_job, evaluate
    from bevlab.report.tables import by_id
    from bevlab.report.values import paper_rows

    if cfg.dataset.kind != "synthetic":
        raise ValueError(
            f"dataset '{cfg.dataset.name}': calibration compares a synthetic world with the "
            f"thesis; use dataset=synthetic_nuscenes or dataset=synthetic_kitti360"
        )
    scheme = cfg.dataset.world.scheme
    if scheme not in TABLE_OF_SCHEME:
        raise ValueError(
            f"dataset.world.scheme: the thesis has baseline numbers for "
            f"{sorted(TABLE_OF_SCHEME)} only, got '{scheme}'"
        )
    table = by_id(TABLE_OF_SCHEME[scheme])
    split = cfg.calibration.split
    with open_dict(cfg):
        cfg.data.max_val_samples = None  # the whole split
    job = build_job(cfg, "eval")  # no weights: the baselines alone
    dm = job.datamodule
    dm.prepare_data()
    dm.setup("validate")
    res = evaluate(job, split)
    names = list(job.space.class_names)
    paper = {p["method"]: p for p in paper_rows(table)}
    seqs = res["IPM"]["sequences"]
    totals = sum(seqs.counts.values())
    true_cells = {c: float(totals[0, i] + totals[2, i]) for i, c in enumerate(names)}
    methods, ok = {}, True
    car_head = next((h for h, c in table.columns if c == "car"), None)
    for thesis_name, ours_name in METHODS.items():
        est = _estimates(res[ours_name]["sequences"], names, table.columns)
        theirs = {h: float(paper[thesis_name][h]) for h, _ in table.columns}
        ref_mean = float(paper[thesis_name][table.mean])
        ref_groups = _group_means(table.columns, list(theirs.values()))
        ref = {"mean": ref_mean, "layout": ref_groups[0], "objects": ref_groups[1],
               "car": theirs[car_head]}  # fmt: skip
        ours = {"mean": est["mean"], "layout": est["layout"], "objects": est["objects"],
                "car": est["classes"][car_head]}  # fmt: skip
        checks = {
            k: abs(ours[k].point - ref[k])
            <= (MEAN_POINTS if k == "mean" else GROUP_RELATIVE * ref[k])
            for k in ref
        }
        ok &= all(checks.values())

        def outside(e, value):
            lo, hi = e.interval()
            return not lo <= value <= hi

        methods[thesis_name] = {
            "iou": {h: e.point for h, e in est["classes"].items()},
            "interval": {h: e.interval() for h, e in est["classes"].items()},
            "thesis": theirs,
            "thesis_outside": [h for h, e in est["classes"].items() if outside(e, theirs[h])],
            **{k: ours[k].point for k in ("mean", "layout", "objects")},
            **{f"{k}_interval": ours[k].interval() for k in ("mean", "layout", "objects")},
            **{f"thesis_{k}": ref[k] for k in ("mean", "layout", "objects")},
            "groups_outside": [
                k for k in ("mean", "layout", "objects") if outside(ours[k], ref[k])
            ],
            "within_tolerance": checks,
        }
    spec = dm.spec
    frames = render_frames(spec, split, LABELLER_TOWNS)
    moving, mix = town_statistics(spec, split)
    return {
        "labeller": {
            "towns": min(LABELLER_TOWNS, spec.splits[split].towns),
            "pv": pv_quality(frames, spec.label_scheme().pv_classes),
            "depth": depth_quality([(f.depth, f.depth_pred) for f in frames]),
        },
        "class_mix": mix,
        "nuscenes_class_mix": {c: per_car(c) for c in NUSCENES_COUNTS},
        "moving_share": moving,
        "nuscenes_moving_share": NUSCENES_MOVING,
        "dataset": cfg.dataset.name,
        "table": table.id,
        "split": split,
        "samples": seqs.samples,
        "sequences": len(seqs.counts),
        "world": OmegaConf.to_container(cfg.dataset.world, resolve=True),
        "methods": methods,
        "true_cells": true_cells,
        "counts": {m: res[m]["sequences"].state() for m in METHODS.values()},
        "targets_met": ok,
    }


def _ci(e: tuple[float, float]) -> str:
    return f"({e[0]:.1f}..{e[1]:.1f})"


def markdown(res: dict) -> str:
    from bevlab.report.stats import MIN_CELLS

    heads = list(next(iter(res["methods"].values()))["iou"])
    lines = [
        f"# {res['dataset']} beside Table {res['table']} (held-out check)",
        "",
        f"{res['samples']} samples in {res['sequences']} sequences of the {res['split']} "
        f"split. IoU in %, 90 % intervals over the split's sequences; † the thesis' value "
        f"lies outside bevlab's interval. Targets: mean within {MEAN_POINTS} points, layout "
        f"mean, object mean and car within {100 * GROUP_RELATIVE:.0f} % of the thesis' "
        f"(✗: missed). All met: **{'yes' if res['targets_met'] else 'no'}**.",
        "",
        "| method | source | " + " | ".join(heads) + " | Mean | layout | objects |",
        "|" + "---|" * (len(heads) + 5),
    ]
    for name, m in res["methods"].items():
        tol = m["within_tolerance"]
        mark = {k: "" if v else " ✗" for k, v in tol.items()}
        out = {h: " †" if h in m["thesis_outside"] + m["groups_outside"] else "" for h in
               [*heads, "mean", "layout", "objects"]}  # fmt: skip
        car = next((h for h in heads if h == "Car"), None)
        lines.append(
            f"| {name} | thesis | " + " | ".join(f"{m['thesis'][h]:.1f}" for h in heads)
            + f" | {m['thesis_mean']:.1f} | {m['thesis_layout']:.1f} | {m['thesis_objects']:.1f} |"
        )  # fmt: skip
        cells = [f"{m['iou'][h]:.1f}{out[h]}{mark['car'] if h == car else ''}" for h in heads]
        lines.append(
            f"| {name} | bevlab | " + " | ".join(cells)
            + f" | {m['mean']:.1f}{out['mean']}{mark['mean']} | "
            f"{m['layout']:.1f}{out['layout']}{mark['layout']} | "
            f"{m['objects']:.1f}{out['objects']}{mark['objects']} |"
        )  # fmt: skip
        lines.append(
            f"| {name} | 90 % | " + " | ".join(_ci(m["interval"][h]) for h in heads)
            + f" | {_ci(m['mean_interval'])} | {_ci(m['layout_interval'])} | "
            f"{_ci(m['objects_interval'])} |"
        )  # fmt: skip
    share = res["moving_share"]
    lines += [
        "",
        "Moving instances: "
        + ", ".join(
            f"{k} {100 * v:.0f} % (nuScenes v1.0-mini attributes: "
            f"{100 * res['nuscenes_moving_share'][k]:.0f} %)"
            for k, v in share.items()
        )
        + ".",
        "",
        "Instances per car in the split's towns (nuScenes v1.0-trainval annotations): "
        + ", ".join(
            f"{c} {v:.3f} ({res['nuscenes_class_mix'][c]:.3f})"
            for c, v in res["class_mix"].items()
            if c != "car"
        )
        + ".",
    ]
    rare = [c for c, n in res["true_cells"].items() if n < MIN_CELLS]
    lines += [
        "",
        "Valid true cells per class: "
        + ", ".join(f"{c} {n:.0f}" for c, n in res["true_cells"].items())
        + (f". Too rare to score (< {MIN_CELLS}): {', '.join(rare)}." if rare else "."),
        "",
    ]
    lab = res["labeller"]
    pv = lab["pv"]
    lines += [
        f"Emulated labellers on sequence 0 of {lab['towns']} towns of the split: PV "
        f"pseudolabels {pv['miou']:.1f} mIoU over the classes present, pixel accuracy "
        f"{pv['pixel_accuracy']:.1f} % ("
        + ", ".join(f"{c} {v:.1f}" for c, v in pv["iou"].items())
        + "); depth (AbsRel / delta1 / RMS log): "
        + "; ".join(
            f"{band} {d['abs_rel']:.3f} / {d['delta1']:.3f} / {d['rms_log']:.3f}"
            for band, d in lab["depth"].items()
        )
        + " (Metric3D v2 ViT-giant2, zero-shot KITTI 0-80 m: 0.051 / 0.989 / 0.080).",
        "",
    ]
    return "\n".join(lines)


def report_dir(cfg) -> Path:
    """``reports/calibration/<calibration.name or the dataset's name>/`` (created)."""
    name = cfg.calibration.name or cfg.dataset.name
    out = Path(cfg.paths.root_dir) / "reports" / "calibration" / name
    out.mkdir(parents=True, exist_ok=True)
    return out


def write_report(out: Path, stem: str, res: dict, md: str) -> None:
    """``<out>/<stem>.json`` and ``.md``, each written atomically; the table printed."""
    from bevlab.formats.files import atomic_write_bytes

    atomic_write_bytes(out / f"{stem}.json", json.dumps(res, indent=1).encode())
    atomic_write_bytes(out / f"{stem}.md", md.encode())
    print(md)


@user_errors_in_one_line("calibration")
def main(argv: list[str]) -> int:
    from bevlab.jobs import configure_process

    cfg = compose_config("calibration", argv)
    configure_process(cfg.trainer)
    res = calibrate(cfg)
    write_report(report_dir(cfg), "calibration", res, markdown(res))
    return 0 if res["targets_met"] else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
