"""The thesis' trends (``reference/method.md``), each checked on a source's numbers
("thesis" or "bevlab"): each check returns its margins (what must be positive for the
trend to hold, as ``stats.Estimate``s with bootstrap replicates) and the verdict is read
from their intervals: holds, does not hold, inconclusive, or not measured.
A finding to report, not an assertion: the same check on the thesis' own numbers shows
that the check reads the table as the thesis does."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from bevlab.report.stats import Estimate, emax, emin, verdict
from bevlab.report.tables import by_id
from bevlab.report.values import RowValues, Unscored

LITTLE = 0.10  # "costs little": at most 10 % of the clean mIoU


class Missing(Exception):
    """A number the check needs was not measured."""


@dataclass
class Finding:
    trend: str
    verdict: str  # holds | does not hold | inconclusive | not measured
    numbers: str


Results = dict[str, list[RowValues]]
Check = Callable[[Results, str], tuple[list[Estimate], str]]


def fmt(e: Estimate, suffix: str = "") -> str:
    """``12.3`` or, with replicates, ``12.3 (10.1..14.2)``: the point and its interval."""
    if e.reps is None:
        return f"{e.point:.1f}{suffix}"
    lo, hi = e.interval()
    return f"{e.point:.1f}{suffix} ({lo:.1f}..{hi:.1f})"


def _row(res: Results, table: str, method: str, source: str, group: str = "") -> RowValues:
    for r in res.get(table, []):
        if r.method == method and r.group == group and r.source == source:
            if r.mean is None:
                raise Missing(f"{table} '{method}'{f' ({group} %)' if group else ''}")
            return r
    raise Missing(f"{table} '{method}'")


def _mean(res: Results, table: str, method: str, source: str, group: str = "") -> Estimate:
    return _row(res, table, method, source, group).estimate()


def beats_baselines(res: Results, src: str) -> tuple[list[Estimate], str]:
    """RendBEV's mean above both baselines', and its gain over the better baseline larger on
    objects than on layout, as a ratio (the baselines' object IoU is small in absolute terms)."""
    margins, parts = [], []
    for tid in ("3.1", "3.2"):
        t = by_id(tid)
        r = _row(res, tid, "RendBEV (M3D v2)", src)
        base = [_row(res, tid, b, src) for b in ("IPM", "Depth Unproj.")]
        lay_r, obj_r = r.group_estimates(t)
        lay_b = emax(*(b.group_estimates(t)[0] for b in base))
        obj_b = emax(*(b.group_estimates(t)[1] for b in base))
        best = emax(*(b.estimate() for b in base))
        gain_obj, gain_lay = obj_r / obj_b, lay_r / lay_b
        margins += [r.estimate() - best, gain_obj - gain_lay]
        parts.append(
            f"{tid}: RendBEV {fmt(r.estimate())} vs better baseline {fmt(best)}, margin "
            f"{fmt(r.estimate() - best)}; objects {fmt(obj_r)} vs {fmt(obj_b)} "
            f"(x{gain_obj.point:.2f}), layout {fmt(lay_r)} vs {fmt(lay_b)} (x{gain_lay.point:.2f})"
        )
    return margins, "; ".join(parts)


def pretraining_helps(res: Results, src: str) -> tuple[list[Estimate], str]:
    margins, parts = [], []
    for tid, fractions in (("3.6", ("5", "10", "20", "40")), ("3.7", ("1", "10", "50"))):
        deltas = [
            _mean(res, tid, "RendBEV (M3D v2)", src, f) - _mean(res, tid, "from scratch", src, f)
            for f in fractions
        ]
        margins += deltas + [deltas[0] - d for d in deltas[1:]]
        parts.append(
            f"{tid} delta " + ", ".join(f"{f} %: {fmt(d)}" for f, d in zip(fractions, deltas))
        )
    return margins, "; ".join(parts)


def more_frames_help(res: Results, src: str) -> tuple[list[Estimate], str]:
    m = [_mean(res, "3.8", s, src) for s in ("t' = t", "t' in t-1..t+1", "t' in t-1..t+6")]
    return [m[1] - m[0], m[2] - m[1]], (
        f"3.8 mean: t {fmt(m[0])}, t-1..t+1 {fmt(m[1])}, t-1..t+6 {fmt(m[2])}"
    )


def noise_costs(res: Results, src: str) -> tuple[list[Estimate], str]:
    clean = _mean(res, "3.10", "none", src)
    small = [clean - _mean(res, "3.10", m, src) for m in ("M3D v2-G -> M3D v2-S", "+-G(0.5 m)")]
    p = "translation G({}), rotation {}"  # the row labels of Table 3.11
    base = _mean(res, "3.11", "translation none, rotation none", src)
    t01 = base - _mean(res, "3.11", p.format("0.1 m", "none"), src)
    t05 = base - _mean(res, "3.11", p.format("0.5 m", "none"), src)
    r1 = base - _mean(res, "3.11", p.format("0.1 m", "G(1 deg)"), src)
    r25 = base - _mean(res, "3.11", p.format("0.5 m", "G(2.5 deg)"), src)
    margins = [clean * LITTLE - d for d in (*small, t01, t05)] + [r1 - t01, r25 - t05]
    return margins, (
        f"mIoU lost: small depth model {fmt(small[0])}, depth noise 0.5 m {fmt(small[1])}, "
        f"translation 0.1 m {fmt(t01)}, 0.5 m {fmt(t05)}; adding rotation 1 deg {fmt(r1)}, "
        f"2.5 deg {fmt(r25)} (little: at most {100 * LITTLE:.0f} % of {clean.point:.1f})"
    )


def _drops(res: Results, table: str, viewpoints: tuple[str, ...], src: str) -> dict[str, Estimate]:
    """Relative mIoU lost (%) on each viewpoint against the Default viewpoint of ``table``."""
    default = _mean(res, table, "Default", src)
    return {n: (default - _mean(res, table, n, src)) / default * 100.0 for n in viewpoints}


def pitch_costs_more(res: Results, src: str) -> tuple[list[Estimate], str]:
    drop = _drops(
        res, "4.2", ("Bottom", "Top-Left", "Pitch --", "Pitch -", "Pitch +", "Pitch ++"), src
    )
    shifts, pitches = [drop["Bottom"], drop["Top-Left"]], [drop[k] for k in drop if "Pitch" in k]
    return [emin(*pitches) - emax(*shifts)], (
        "4.2 change vs Default: " + ", ".join(f"{k} {fmt(-v, ' %')}" for k, v in drop.items())
    )


def mix_generalises(res: Results, src: str) -> tuple[list[Estimate], str]:
    parts, margins = [], []
    for n in ("Pitch --", "Pitch -", "Pitch +", "Pitch ++"):
        mix, base = _mean(res, "4.4", n, src), _mean(res, "4.2", n, src)
        margins.append(mix - base)
        parts.append(f"{n}: mix {fmt(mix)} vs Default-trained {fmt(base)}")
    return margins, "; ".join(parts)


TRENDS: tuple[tuple[str, Check], ...] = (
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


def motion_recovered(res: Results, src: str) -> tuple[list[Estimate], str]:
    """The best of the strategies (masking, masking what moved, BEV flow, gated BEV flow)
    against plain RendBEV, static world as the top."""
    t = by_id("motion")
    static, plain, *rest = (_row(res, "motion", r.method, src).group_estimates(t) for r in t.rows)
    options = tuple(zip(("masking", "masking what moved", "flow", "gated flow"), rest))
    lost = static[1] - plain[1]
    name, best = max(options, key=lambda x: x[1][1].point)
    ious = f"object IoU static {fmt(static[1])}, plain {fmt(plain[1])}, " + ", ".join(
        f"{n} {fmt(v[1])}" for n, v in options
    )
    layout = "layout " + " / ".join(f"{x[0].point:.1f}" for x in (static, plain, *rest))
    if lost.point <= 0:
        return [lost], (
            f"{ious}: plain RendBEV loses no object IoU to motion here, so there is nothing "
            f"to recover (not measurable at this training length); {layout}"
        )
    recovered = (best[1] - plain[1]) / lost
    margins = [lost, recovered - 0.5, best[0] - plain[0] + 0.5]
    return margins, (
        f"{ious}; the better ({name}) recovers {100 * recovered.point:.0f} % of the loss; {layout}"
    )


def objects_seen(res: Results, src: str) -> tuple[list[Estimate], str]:
    """The better measured option of the objects table (by object IoU) above the thesis'
    RendBEV and depth unprojection on objects, its layout within 1 point of the default's
    (options not measured yet are named and left out; none measured: not measured)."""
    t = by_id("objects")
    unproj, default = (
        (r.method, _row(res, "objects", r.method, src).group_estimates(t)) for r in t.rows[:2]
    )
    options, missing = [], []
    for r in t.rows[2:]:
        try:
            options.append((r.method, _row(res, "objects", r.method, src).group_estimates(t)))
        except Missing:
            missing.append(f"'{r.method}'")
    if not options:
        raise Missing(f"objects: every option ({', '.join(missing)})")
    name, best = max(options, key=lambda x: x[1][1].point)
    margins = [
        best[1] - default[1][1],
        best[1] - unproj[1][1],
        best[0] - default[1][0] + 1.0,
    ]
    parts = ", ".join(f"{m} {fmt(v[1])}" for m, v in (unproj, default, *options))
    return margins, (
        f"object IoU {parts}; the better option: '{name}' (layout {fmt(best[0])} vs "
        f"{fmt(default[1][0])}; object IoU over the default {fmt(margins[0])}, over depth "
        f"unprojection {fmt(margins[1])})"
        + (f"; not measured yet: {', '.join(missing)}" if missing else "")
    )


def random_rigs_robust(res: Results, src: str) -> tuple[list[Estimate], str]:
    drops = _drops(res, "4.2-random", ("Pitch --", "Pitch -", "Pitch +", "Pitch ++"), src)
    return [10.0 - d for d in drops.values()], ", ".join(
        f"{k} {fmt(-v, ' %')}" for k, v in drops.items()
    )


# bevlab's own targets (beyond the thesis), checked on bevlab's numbers only
TARGETS: tuple[tuple[str, Check], ...] = (
    (
        "moving objects: the best strategy (masking, of everything or of what moved; BEV flow, "
        "ungated or gated) recovers at least half of the object IoU that plain RendBEV loses "
        "between the static and the moving world, without losing layout IoU (0.5 points)",
        motion_recovered,
    ),
    (
        "objects: the better option (object-aware rendering or weights counted on rendered "
        "pixels) beats the thesis' RendBEV and depth unprojection on object IoU, its layout "
        "IoU within 1 point of RendBEV's",
        objects_seen,
    ),
    (
        "viewpoints: random rigs + gravity lifting lose at most 10 % relative mIoU on every "
        "pitched viewpoint",
        random_rigs_robust,
    ),
)


def check_trends(res: Results, source: str, checks=TRENDS) -> list[Finding]:
    """Each trend's verdict from its margins' intervals (``stats.verdict``): holds, does
    not hold, inconclusive, or not measured."""
    out = []
    for text, check in checks:
        try:
            margins, numbers = check(res, source)
            out.append(Finding(text, verdict(margins), numbers))
        except Missing as e:
            out.append(Finding(text, "not measured", f"missing: {e}"))
        except Unscored as e:
            out.append(Finding(text, "not measured", str(e)))
    return out


# the tables whose rows enter a trend or a target: their runs train with several seeds
TREND_TABLES = (
    "3.1",
    "3.2",
    "3.6",
    "3.7",
    "3.8",
    "3.10",
    "3.11",
    "4.2",
    "4.4",
    "motion",
    "objects",
    "4.2-random",
)
