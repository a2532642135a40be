"""``python -m bevlab.audit.calibration [overrides]`` (``make calibrate ARGS=...``): the
non-learned baselines on a synthetic world beside the thesis' numbers.

IPM and depth unprojection need no training, so they can calibrate the world without
any learned method being run on it: per class, on the whole evaluation split, beside
Table 3.1 (nuScenes-like scheme) or 3.2 (KITTI-360-like), with the layout and object
means; a world is calibrated when each baseline's mean is within ``MEAN_POINTS`` of the
thesis' and each group mean within ``GROUP_RELATIVE`` of it. Also the valid true cells
of each class in the split (``report.stats.MIN_CELLS`` are needed to score a class).
Writes ``reports/calibration/<name>/calibration.md`` and ``.json``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from bevlab.cli import user_errors_in_one_line
from bevlab.config import compose_config

# nuScenes v1.0-mini's attribute annotations (the devkit tutorial's list_attributes()):
# vehicle.moving 2715, parked 4674, stopped 1545; pedestrian.moving 3875, standing 1029,
# sitting_lying_down 111
NUSCENES_MOVING = {
    "vehicles": 2715 / (2715 + 4674 + 1545),
    "pedestrians": 3875 / (3875 + 1029 + 111),
}
VEHICLES = ("car", "truck", "bus", "trailer", "construction_vehicle", "motorcycle", "bicycle")
MEAN_POINTS = 1.5  # |bevlab mean - thesis mean| in IoU points
GROUP_RELATIVE = 0.30  # |bevlab group mean - thesis group mean| / thesis group mean
TABLE_OF_SCHEME = {"nuscenes": "3.1", "kitti360": "3.2"}
METHODS = {"IPM": "IPM", "Depth Unproj.": "depth_unprojection"}  # thesis row -> bevlab


def _group_means(columns, values: list[float]) -> tuple[float, float]:
    from bevlab.report.tables import OBJECTS

    lay = [v for (_, c), v in zip(columns, values) if c not in OBJECTS]
    obj = [v for (_, c), v in zip(columns, values) if c in OBJECTS]
    return sum(lay) / len(lay), sum(obj) / len(obj)


def moving_shares(spec, split: str) -> dict[str, float]:
    """The share of vehicle and pedestrian instances that move, over the towns of a split
    (agents with a speed vs parked boxes and standing agents), beside nuScenes'."""
    import torch

    from bevlab.world.materials import M
    from bevlab.world.town import Town

    veh = torch.tensor([M[c] for c in VEHICLES])
    counts = {"vehicles": [0, 0], "pedestrians": [0, 0]}  # moving, all
    for town_index in range(spec.splits[split].towns):
        town = Town.generate(spec.town_seed(split, town_index), spec.world)
        a = town.agents
        moving = a.speed != 0
        for kind, sel in (("vehicles", torch.isin(a.material, veh)),
                          ("pedestrians", a.material == M["pedestrian"])):  # fmt: skip
            counts[kind][0] += int((sel & moving).sum())
            counts[kind][1] += int(sel.sum())
        counts["vehicles"][1] += int(torch.isin(town.box_material, veh).sum())
    return {k: m / n if n else float("nan") for k, (m, n) in counts.items()}


def calibrate(cfg) -> dict:
    """The baselines of ``cfg``'s synthetic world on ``calibration.split`` against the
    thesis' table of its scheme (see the module docstring)."""
    from omegaconf import OmegaConf, open_dict

    from bevlab.jobs import build_datamodule, evaluate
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
    dm = build_datamodule(cfg, "supervised")
    dm.prepare_data()
    dm.setup("validate")
    res = evaluate(cfg, dm, None, split)
    names = list(cfg.dataset.class_names)
    paper = {p["method"]: p for p in paper_rows(table)}
    seqs = res["IPM"]["sequences"]
    totals = sum(seqs.counts.values())
    true_cells = {c: float(totals[0, i] + totals[2, i]) for i, c in enumerate(names)}
    methods, ok = {}, True
    for thesis_name, ours_name in METHODS.items():
        iou = res[ours_name]["iou"]
        ours = [100 * float(iou[names.index(c)]) for _, c in table.columns]
        theirs = [float(paper[thesis_name][h]) for h, _ in table.columns]
        mean, ref_mean = sum(ours) / len(ours), float(paper[thesis_name][table.mean])
        groups, ref_groups = _group_means(table.columns, ours), _group_means(table.columns, theirs)
        checks = {
            "mean": abs(mean - ref_mean) <= MEAN_POINTS,
            "layout": abs(groups[0] - ref_groups[0]) <= GROUP_RELATIVE * ref_groups[0],
            "objects": abs(groups[1] - ref_groups[1]) <= GROUP_RELATIVE * ref_groups[1],
        }
        ok &= all(checks.values())
        methods[thesis_name] = {
            "iou": dict(zip([h for h, _ in table.columns], ours)),
            "thesis": dict(zip([h for h, _ in table.columns], theirs)),
            "mean": mean,
            "thesis_mean": ref_mean,
            "layout": groups[0],
            "thesis_layout": ref_groups[0],
            "objects": groups[1],
            "thesis_objects": ref_groups[1],
            "within_tolerance": checks,
        }
    spec = dm.spec
    return {
        "moving_share": moving_shares(spec, split),
        "nuscenes_moving_share": NUSCENES_MOVING,
        "dataset": cfg.dataset.name,
        "table": table.id,
        "split": split,
        "samples": seqs.samples,
        "sequences": len(seqs.counts),
        "world": OmegaConf.to_container(cfg.dataset.world, resolve=True),
        "methods": methods,
        "true_cells": true_cells,
        "calibrated": ok,
    }


def markdown(res: dict) -> str:
    from bevlab.report.stats import MIN_CELLS

    heads = list(next(iter(res["methods"].values()))["iou"])
    lines = [
        f"# Calibration of {res['dataset']} against Table {res['table']}",
        "",
        f"{res['samples']} samples in {res['sequences']} sequences of the {res['split']} "
        f"split. IoU in %. Tolerances: mean within {MEAN_POINTS} points, layout and object "
        f"means within {100 * GROUP_RELATIVE:.0f} % of the thesis'. Calibrated: "
        f"**{'yes' if res['calibrated'] else 'no'}**.",
        "",
        "| method | source | " + " | ".join(heads) + " | Mean | layout | objects |",
        "|" + "---|" * (len(heads) + 5),
    ]
    for name, m in res["methods"].items():
        mark = {k: "" if v else " ✗" for k, v in m["within_tolerance"].items()}
        lines.append(
            f"| {name} | thesis | " + " | ".join(f"{m['thesis'][h]:.1f}" for h in heads)
            + f" | {m['thesis_mean']:.1f} | {m['thesis_layout']:.1f} | {m['thesis_objects']:.1f} |"
        )  # fmt: skip
        lines.append(
            f"| {name} | bevlab | " + " | ".join(f"{m['iou'][h]:.1f}" for h in heads)
            + f" | {m['mean']:.1f}{mark['mean']} | {m['layout']:.1f}{mark['layout']} | "
            f"{m['objects']:.1f}{mark['objects']} |"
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
    ]
    rare = [c for c, n in res["true_cells"].items() if n < MIN_CELLS]
    lines += [
        "",
        "Valid true cells per class: "
        + ", ".join(f"{c} {n:.0f}" for c, n in res["true_cells"].items())
        + (f". Too rare to score (< {MIN_CELLS}): {', '.join(rare)}." if rare else "."),
        "",
    ]
    return "\n".join(lines)


@user_errors_in_one_line("calibration")
def main(argv: list[str]) -> int:
    from bevlab.formats.files import atomic_write_bytes
    from bevlab.jobs import configure_process

    cfg = compose_config("calibration", argv)
    configure_process(cfg.trainer)
    res = calibrate(cfg)
    out = (
        Path(cfg.paths.root_dir)
        / "reports"
        / "calibration"
        / (cfg.calibration.name or cfg.dataset.name)
    )
    out.mkdir(parents=True, exist_ok=True)
    md = markdown(res)
    atomic_write_bytes(out / "calibration.json", json.dumps(res, indent=1).encode())
    atomic_write_bytes(out / "calibration.md", md.encode())
    print(md)
    return 0 if res["calibrated"] else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
