"""The thesis' trends (``reference/method.md``), each checked on a source's numbers
("thesis" or "bevlab"): holds, does not hold, or not measured (a run is missing).
A finding to report, not an assertion: the same check on the thesis' own numbers shows
that the check reads the table as the thesis does."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from bevlab.report.tables import OBJECTS, Table, by_id
from bevlab.report.values import RowValues

LITTLE = 0.10  # "costs little": at most 10 % of the clean mIoU


class Missing(Exception):
    """A number the check needs was not measured."""


@dataclass
class Finding:
    trend: str
    verdict: str  # holds | does not hold | not measured
    numbers: str


Results = dict[str, list[RowValues]]


def _row(res: Results, table: str, method: str, source: str, group: str = "") -> RowValues:
    for r in res.get(table, []):
        if r.method == method and r.group == group and r.source == source:
            if r.mean is None:
                raise Missing(f"{table} '{method}'{f' ({group} %)' if group else ''}")
            return r
    raise Missing(f"{table} '{method}'")


def _split_mean(table: Table, r: RowValues) -> tuple[float, float]:
    """(layout mean, object mean) of a row, over the table's columns."""
    lay = [v for (_, c), v in zip(table.columns, r.values) if c not in OBJECTS]
    obj = [v for (_, c), v in zip(table.columns, r.values) if c in OBJECTS]
    return sum(lay) / len(lay), sum(obj) / len(obj)


def beats_baselines(res: Results, src: str) -> tuple[bool, str]:
    """RendBEV's mean above both baselines', and its gain over the better baseline larger on
    objects than on layout, as a ratio (the baselines' object IoU is small in absolute terms)."""
    ok, parts = True, []
    for tid in ("3.1", "3.2"):
        t = by_id(tid)
        r = _row(res, tid, "RendBEV (M3D v2)", src)
        base = [_row(res, tid, b, src) for b in ("IPM", "Depth Unproj.")]
        lay_r, obj_r = _split_mean(t, r)
        lay_b = max(_split_mean(t, b)[0] for b in base)
        obj_b = max(_split_mean(t, b)[1] for b in base)
        best = max(b.mean for b in base)
        gain_obj, gain_lay = obj_r / max(obj_b, 1e-6), lay_r / max(lay_b, 1e-6)
        ok &= r.mean > best and gain_obj > gain_lay
        parts.append(
            f"{tid}: RendBEV {r.mean:.1f} vs better baseline {best:.1f}; objects {obj_r:.1f} vs "
            f"{obj_b:.1f} (x{gain_obj:.2f}), layout {lay_r:.1f} vs {lay_b:.1f} (x{gain_lay:.2f})"
        )
    return ok, "; ".join(parts)


def pretraining_helps(res: Results, src: str) -> tuple[bool, str]:
    ok, parts = True, []
    for tid, fractions in (("3.6", ("5", "10", "20", "40")), ("3.7", ("1", "10", "50"))):
        deltas = [
            _row(res, tid, "RendBEV (M3D v2)", src, f).mean
            - _row(res, tid, "from scratch", src, f).mean
            for f in fractions
        ]
        ok &= all(d > 0 for d in deltas) and deltas[0] == max(deltas)
        parts.append(
            f"{tid} delta " + ", ".join(f"{f} %: {d:+.1f}" for f, d in zip(fractions, deltas))
        )
    return ok, "; ".join(parts)


def more_frames_help(res: Results, src: str) -> tuple[bool, str]:
    m = [_row(res, "3.8", s, src).mean for s in ("t' = t", "t' in t-1..t+1", "t' in t-1..t+6")]
    return m[0] < m[1] < m[2], f"3.8 mean: t {m[0]:.1f}, t-1..t+1 {m[1]:.1f}, t-1..t+6 {m[2]:.1f}"


def noise_costs(res: Results, src: str) -> tuple[bool, str]:
    clean = _row(res, "3.10", "none", src).mean
    small = [clean - _row(res, "3.10", m, src).mean for m in ("M3D v2-G -> M3D v2-S", "+-G(0.5 m)")]
    p = "translation G({}), rotation {}"  # the row labels of Table 3.11
    base = _row(res, "3.11", "translation none, rotation none", src).mean
    t01 = base - _row(res, "3.11", p.format("0.1 m", "none"), src).mean
    t05 = base - _row(res, "3.11", p.format("0.5 m", "none"), src).mean
    r1 = base - _row(res, "3.11", p.format("0.1 m", "G(1 deg)"), src).mean
    r25 = base - _row(res, "3.11", p.format("0.5 m", "G(2.5 deg)"), src).mean
    little = all(d <= LITTLE * clean for d in (*small, t01, t05))
    ok = little and r1 > t01 and r25 > t05
    return ok, (
        f"mIoU lost: small depth model {small[0]:+.1f}, depth noise 0.5 m {small[1]:+.1f}, "
        f"translation 0.1 m {t01:+.1f}, 0.5 m {t05:+.1f}; adding rotation 1 deg {r1:+.1f}, "
        f"2.5 deg {r25:+.1f} (little: at most {100 * LITTLE:.0f} % of {clean:.1f})"
    )


def _drops(res: Results, table: str, viewpoints: tuple[str, ...], src: str) -> dict[str, float]:
    """Relative mIoU lost (%) on each viewpoint against the Default viewpoint of ``table``."""
    default = _row(res, table, "Default", src).mean
    return {n: 100 * (default - _row(res, table, n, src).mean) / default for n in viewpoints}


def pitch_costs_more(res: Results, src: str) -> tuple[bool, str]:
    drop = _drops(
        res, "4.2", ("Bottom", "Top-Left", "Pitch --", "Pitch -", "Pitch +", "Pitch ++"), src
    )
    shifts, pitches = [drop["Bottom"], drop["Top-Left"]], [drop[k] for k in drop if "Pitch" in k]
    return min(pitches) > max(shifts), (
        "4.2 change vs Default: " + ", ".join(f"{k} {-v:+.0f} %" for k, v in drop.items())
    )


def mix_generalises(res: Results, src: str) -> tuple[bool, str]:
    parts, ok = [], True
    for n in ("Pitch --", "Pitch -", "Pitch +", "Pitch ++"):
        mix, base = _row(res, "4.4", n, src).mean, _row(res, "4.2", n, src).mean
        ok &= mix > base
        parts.append(f"{n}: mix {mix:.1f} vs Default-trained {base:.1f}")
    return ok, "; ".join(parts)


TRENDS: tuple[tuple[str, Callable[[Results, str], tuple[bool, str]]], ...] = (
    ("RendBEV beats both label-free baselines, most clearly on object classes", beats_baselines),
    (
        "RendBEV pretraining beats training from scratch, most at the smallest label fraction",
        pretraining_helps,
    ),
    ("more target frames help", more_frames_help),
    ("small depth and translation noise cost little, rotation noise more", noise_costs),
    ("pitch shifts cost more than translations", pitch_costs_more),
    ("training on a mix of viewpoints degrades less on unseen viewpoints", mix_generalises),
)


def motion_recovered(res: Results, src: str) -> tuple[bool, str]:
    """The better of masking and BEV flow against plain RendBEV, static world as the top."""
    t = by_id("motion")
    static, plain, masked, flow = (
        _split_mean(t, _row(res, "motion", m, src))
        for m in (
            "static world (upper reference)",
            "moving world, plain RendBEV",
            "moving world, dynamic-class masking",
            "moving world, BEV flow",
        )
    )
    lost = static[1] - plain[1]
    name, best = max((("masking", masked), ("flow", flow)), key=lambda x: x[1][1])
    ious = (
        f"object IoU static {static[1]:.1f}, plain {plain[1]:.1f}, masking {masked[1]:.1f}, "
        f"flow {flow[1]:.1f}"
    )
    layout = f"layout {static[0]:.1f} / {plain[0]:.1f} / {masked[0]:.1f} / {flow[0]:.1f}"
    if lost <= 0:
        return False, (
            f"{ious}: plain RendBEV loses no object IoU to motion here, so there is nothing "
            f"to recover (not measurable at this training length); {layout}"
        )
    recovered = (best[1] - plain[1]) / lost
    ok = recovered >= 0.5 and best[0] >= plain[0] - 0.5
    return ok, f"{ious}; the better ({name}) recovers {100 * recovered:.0f} % of the loss; {layout}"


def random_rigs_robust(res: Results, src: str) -> tuple[bool, str]:
    drops = _drops(res, "4.2-random", ("Pitch --", "Pitch -", "Pitch +", "Pitch ++"), src)
    return max(drops.values()) <= 10.0, ", ".join(f"{k} {-v:+.1f} %" for k, v in drops.items())


# bevlab's own targets (beyond the thesis), checked on bevlab's numbers only
TARGETS: tuple[tuple[str, Callable[[Results, str], tuple[bool, str]]], ...] = (
    (
        "moving objects: the better strategy (masking or BEV flow) recovers at least half of the "
        "object IoU that plain RendBEV loses between the static and the moving world, without "
        "losing layout IoU (0.5 points)",
        motion_recovered,
    ),
    (
        "viewpoints: random rigs + gravity lifting lose at most 10 % relative mIoU on every "
        "pitched viewpoint",
        random_rigs_robust,
    ),
)


def check_trends(res: Results, source: str, checks=TRENDS) -> list[Finding]:
    out = []
    for text, check in checks:
        try:
            ok, numbers = check(res, source)
            out.append(Finding(text, "holds" if ok else "does not hold", numbers))
        except Missing as e:
            out.append(Finding(text, "not measured", f"missing: {e}"))
    return out
