"""The audit's files: ``audit.json`` (every number, NaN as null) and ``audit.md`` (tables)."""

from __future__ import annotations

import json
import math
from pathlib import Path

from bevlab.audit.landing import CATEGORIES
from bevlab.formats.files import atomic_write_bytes


def _clean(x):
    """NaN and inf as None, recursively (JSON has no NaN)."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    return x


def _pct(v: float | None) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{100 * v:.1f}"


def _table(head: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


def markdown(res: dict) -> str:
    names, objects = res["classes"], set(res["object_classes"])
    s, t = res["summary"], res["targets"]
    opt = res["optimum"]
    out = [
        f"# Supervision audit: {res['dataset']}, experiment {res['experiment']} "
        f"({res['profile']} profile)",
        "",
        f"{res['samples']} samples of the {res['split']} split; target offsets "
        f"{res['offsets']}; depth {t['depth_source']} (noise {t['depth_noise']} m), pose noise "
        f"{t['pose_trans_sigma']} m / {t['pose_rot_sigma']} deg, PV labels {t['pv_source']}; "
        f"renderer {res['renderer']} (ray stride {res['ray_stride']}). Near / far: the "
        f"training depth's point before / after {res['near_far_m']:g} m ahead. All numbers "
        f"in %.",
        "",
        "## Summary",
        "",
        _table(
            ["", "layout", "objects"],
            [
                [
                    "true BEV rendered vs training PV labels (IoU)",
                    _pct(s["layout_iou"]),
                    _pct(s["objects_iou"]),
                ],
                [
                    "true BEV rendered vs PV ground truth (IoU)",
                    _pct(s.get("layout_iou_pv_truth")),
                    _pct(s.get("objects_iou_pv_truth")),
                ],
                [
                    f"loss optimum ({opt['samples']} samples, {opt['steps']} Adam steps; mIoU "
                    f"{_pct(s['optimum_miou'])})",
                    _pct(s["optimum_layout_miou"]),
                    _pct(s["optimum_objects_miou"]),
                ],
                *[
                    [
                        f"{k} on the same samples (mIoU {_pct(m['miou'])})",
                        _pct(m["layout_miou"]),
                        _pct(m["objects_miou"]),
                    ]
                    for k, m in opt["methods"].items()
                    if k != "optimum"
                ],
            ],
        ),  # fmt: skip
        "",
        "## Agreement of the true BEV, rendered into the training targets, per class",
        "",
        "P / R / IoU against the training PV labels (all, near, far) and the PV ground truth; "
        "used: share of the class' valid target pixels that enter the loss; observed: share "
        "of its valid true BEV cells that some loss pixel samples."
        + (f" No PV ground truth: {res['pv_truth_missing']}." if res["pv_truth_missing"] else ""),
        "",
    ]
    a = res["agreement"]
    gt = a.get("pv_truth")
    rows = []
    for i, n in enumerate(names):
        al = a["training"]["all"]
        rows.append([
            n + (" (object)" if n in objects else ""),
            _pct(al["precision"][i]), _pct(al["recall"][i]), _pct(al["iou"][i]),
            _pct(a["training"]["near"]["iou"][i]), _pct(a["training"]["far"]["iou"][i]),
            _pct(gt["all"]["iou"][i]) if gt else "-",
            _pct(res["used_share"][i]), _pct(res["observed_share"][i]),
            f"{res['target_pixels'][i]:.0f}", f"{res['true_cells'][i]:.0f}",
        ])  # fmt: skip
    head = ["class", "P", "R", "IoU", "IoU near", "IoU far", "IoU vs PV truth", "used",
            "observed", "target pixels", "true cells"]  # fmt: skip
    out += [_table(head, rows), ""]
    if res["landing"] is not None:
        out += [
            "## Where object pixels of target frames land in the reference BEV",
            "",
            "Share of each object class' valid target pixels (true PV class) by where the "
            "training geometry puts them around the true footprint (`bevlab.audit.landing`); "
            "moved: the true geometry misses the footprint (the object moved).",
            "",
        ]
        rows = [
            [n, f"{d['pixels']:.0f}", *[_pct(d[c]) for c in CATEGORIES], _pct(d["moved"])]
            for n, d in res["landing"].items()
        ]
        out += [_table(["class", "pixels", *CATEGORIES, "moved"], rows), ""]
    m = opt["methods"]
    out += [
        "## Loss optimum per class",
        "",
        f"Free BEV logits fitted to the training loss ({opt['samples']} samples, "
        f"{opt['steps']} Adam steps, lr {opt['lr']:g}), scored like a model, beside the "
        f"label-free baselines on the same samples; cells: predicted vs true valid cells.",
        "",
        _table(
            [
                "class",
                "optimum IoU",
                *[f"{k} IoU" for k in m if k != "optimum"],
                "predicted cells",
                "true cells",
            ],
            [
                [
                    n,
                    *[_pct(m[k]["iou"][i]) for k in m],
                    f"{opt['predicted_cells'][i]:.0f}",
                    f"{opt['true_cells'][i]:.0f}",
                ]
                for i, n in enumerate(names)
            ],
        ),  # fmt: skip
        "",
    ]
    return "\n".join(out)


def write_audit(res: dict, out_dir: Path) -> tuple[Path, Path]:
    """``audit.json`` and ``audit.md`` in ``out_dir``, each written atomically."""
    out_dir.mkdir(parents=True, exist_ok=True)
    js, md = out_dir / "audit.json", out_dir / "audit.md"
    atomic_write_bytes(js, json.dumps(_clean(res), indent=1).encode())
    atomic_write_bytes(md, markdown(res).encode())
    return js, md
