"""The benchmark report: the results table with each figure's target (``TARGETS``: data,
checked), the models table and the utilisation table."""

from __future__ import annotations

from bevlab.bench.models import MODELS, SIZES
from bevlab.bench.networks import CANDIDATES
from bevlab.bench.utilisation import (
    UTILISATION_VARIANTS,
)

# each figure's target: (comparison, value); the table marks it met or missed
TARGETS = {
    "world/frames_per_s": (">=", 25.0),
    "render/throughput_vs_grid_sample": (">=", 0.8),
    "lifting/cost_vs_grid_sample": ("<=", 1.1),
    "step/data_share": ("<=", 0.05),
    "step/render_loss_share": ("<=", 0.10),
    "train/peak_rss_mib": ("<=", 4096.0),
    "scaling/frames_vs_linear": ("<=", 1.2),
    "scaling/pixels_vs_linear": ("<=", 1.2),
    "scaling/volumetric_vs_linear": ("<=", 1.2),
    "options/eager_loss_vs_fp32": (">", 1.0),  # compiling the loss terms helps
    "options/bf16_vs_fp32": ("<", 1.0),
    "options/compiled_vs_fp32": ("<", 1.0),
    "glibc/kept_vs_glibc": ("<", 1.0),
}
COMPARE = {">=": float.__ge__, "<=": float.__le__, ">": float.__gt__, "<": float.__lt__}


def target_cell(res: dict, key: str) -> str:
    """``<comparison> <value>: met | missed`` for a figure with a target, else empty."""
    if key not in TARGETS or not isinstance(res.get(key), (int, float)):
        return ""
    op, value = TARGETS[key]
    return f"{op} {value:g}: {'met' if COMPARE[op](float(res[key]), value) else 'missed'}"


def results_table(res: dict) -> list[str]:
    """The figures of ``make bench`` with their targets (``TARGETS``), one row each."""

    def option(name: str) -> str:
        if f"options/{name}_vs_fp32" not in res:
            return f"failed: {res[f'options/{name}_error']}"
        return (
            f"{res[f'options/{name}_vs_fp32']:.2f}x ({res[f'options/{name}_step_s']:.2f} vs "
            f"{res['options/fp32_step_s']:.2f} s; first step {res[f'options/{name}_first_step_s']:.0f} s)"
        )

    rows = [
        ("world frames/s (1 thread, 192x96, 64x64 BEV)", f"{res['world/frames_per_s']:.1f}", "world/frames_per_s"),
        ("depth renderer throughput / bare grid_sample of as many points", f"{res['render/throughput_vs_grid_sample']:.2f}", "render/throughput_vs_grid_sample"),
        (f"depth renderer / bare grid_sample of every pixel ({res['render/valid_fraction']:.0%} valid)", f"{res['render/throughput_vs_every_pixel']:.2f}", ""),
        ("object-aware depth renderer (17 % object pixels, max of 4 points) / depth renderer", f"{res['render/objects_vs_depth']:.2f}x", ""),
        ("lifting cost / bare grid_sample", f"{res['lifting/cost_vs_grid_sample']:.2f}", "lifting/cost_vs_grid_sample"),
        ("training step (default job, quick)", f"{res['step/step_s']:.3f} s", ""),
        (f"data wait / step ({res['data/num_workers']} worker)", f"{res['step/data_share']:.1%}", "step/data_share"),
        ("render+loss / step", f"{res['step/render_loss_share']:.1%}", "step/render_loss_share"),
        ("forward / backward+optimiser", f"{res['step/forward_s']:.3f} / {res['step/backward_optimizer_s']:.3f} s", ""),
        (f"dataloader samples/s (cached, {res['data/num_workers']} worker)", f"{res['data/samples_per_s']:.0f}", ""),
        ("peak RSS of bevlab-train (30 steps)", f"{res['train/peak_rss_mib']:.0f} MiB", "train/peak_rss_mib"),
        ("render+loss, 8 vs 1 target frames, per frame", f"{res['scaling/frames_vs_linear']:.2f}x linear ({res['scaling/frames_slope_s_per_frame'] * 1000:.1f} ms/frame)", "scaling/frames_vs_linear"),
        ("render+loss, 4x pixels, per pixel", f"{res['scaling/pixels_vs_linear']:.2f}x linear", "scaling/pixels_vs_linear"),
        ("volumetric, 64 vs 16 samples, per sample", f"{res['scaling/volumetric_vs_linear']:.2f}x linear ({res['scaling/volumetric_slope_s_per_sample'] * 1000:.1f} ms/sample)", "scaling/volumetric_vs_linear"),
        ("RendBEV step, volumetric (field, m=32) / depth-based", f"{res['volstep/volumetric_32_vs_depth']:.1f}x ({res['volstep/volumetric_32_s']:.2f} vs {res['volstep/depth_s']:.2f} s; memory {res['volstep/volumetric_32_mib']:.0f} vs {res['volstep/depth_mib']:.0f} MiB); thesis: about 8x", ""),
        ("RendBEV step, volumetric (field, m=64) / depth-based", f"{res['volstep/volumetric_64_vs_depth']:.1f}x ({res['volstep/volumetric_64_s']:.2f} s; memory {res['volstep/volumetric_64_mib']:.0f} MiB)", ""),
        ("training step, loss terms eager / compiled (loss.compile=false; default true)", option("eager_loss"), "options/eager_loss_vs_fp32"),
        ("training step, bf16 autocast / fp32 (trainer.precision=bf16-mixed)", option("bf16"), "options/bf16_vs_fp32"),
        ("training step, network compiled / eager (model.compile=true)", option("compiled"), "options/compiled_vs_fp32"),
    ]  # fmt: skip
    if "glibc/step_s" in res:
        res = res | {"glibc/kept_vs_glibc": res["step/step_s"] / res["glibc/step_s"]}
        rows += [
            ("training step, freed memory kept / glibc's default (trainer.keep_freed_memory)", f"{res['glibc/kept_vs_glibc']:.2f}x ({res['step/step_s']:.2f} vs {res['glibc/step_s']:.2f} s; render+loss {res['step/render_loss_s']:.3f} vs {res['glibc/render_loss_s']:.3f} s)", "glibc/kept_vs_glibc"),
            ("render+loss, 8 vs 1 target frames, per frame, glibc's default allocator", f"{res['glibc/frames_8_s'] / res['glibc/frames_1_s'] / 8:.2f}x linear", ""),
        ]  # fmt: skip
    lines = ["| figure | value | target |", "|---|---|---|"]
    lines += [f"| {label} | {value} | {target_cell(res, key)} |" for label, value, key in rows]
    if res["machine/busy"]:
        lines.insert(
            0, f"**Busy machine** (1-minute load {res['machine/load_1min']:.1f}): not comparable.\n"
        )
    return lines


def model_table(res: dict) -> list[str]:
    lines = [
        "",
        "| model | size | input -> BEV | backbone | params (M) | latency b=1 (s) | forward peak (MiB) |",
        "|---|---|---|---|---|---|---|",
    ]
    for name in MODELS:
        for size in SIZES:
            r = {
                k.split("/")[-1]: v for k, v in res.items() if k.startswith(f"model/{name}/{size}/")
            }
            lines.append(
                f"| {name} | {size} | {r['input']} | {r['backbone']} | {r['params_m']:.1f} "
                f"| {r['latency_s']:.3f} | {r['peak_mib']:.0f} |"
            )
    return lines


def network_table(res: dict) -> list[str]:
    """The quick profile's candidate networks (``conf/net``) and SkyEye (the quick matrix's
    most common network): FLOPs, parameters, step time."""
    lines = [
        "",
        f"Candidate quick networks, and SkyEye (`model=skyeye`, not a candidate: most of the "
        f"quick matrix's runs): one training step of the default job (batch "
        f"{res['net/batch_size']}, {res['net/threads']} threads, one cached batch, medians).",
        "",
        "| network | overrides | forward + backward (GFLOP) | params (M) | step (s) | step / reference | time to accuracy |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, overrides in CANDIDATES.items():
        r = {k.split("/")[-1]: v for k, v in res.items() if k.startswith(f"net/{name}/")}
        lines.append(
            f"| {name} | {' '.join(overrides) or '(profile=quick)'} | {r['forward_gflop']:.1f} + "
            f"{r['backward_gflop']:.1f} | {r['params_m']:.2f} | {r['step_s']:.2f} "
            f"| {r['step_vs_reference']:.2f} | {accuracy_cell(res, name)} |"
        )
    return lines


def accuracy_cell(res: dict, name: str) -> str:
    """A candidate's time to accuracy (``bench.networks.time_to_accuracy``), or why not."""
    key = f"tta/{name}"
    if f"{key}/steps" not in res:
        return res.get(f"{key}/status", "not measured")
    mins = res[f"{key}/minutes"]
    return (
        f"{res[f'{key}/steps']} steps, {'?' if mins is None else f'{mins:.1f}'} training min "
        f"(within 0.5 of {res[f'{key}/value']:.1f}; {res[f'{key}/seeds']} seeds)"
    )


def headline(res: dict) -> list[str]:
    """The first line of ``make bench``'s report: the default job's time to accuracy."""
    return [
        f"**Time to accuracy of the default job** (issue 38's target: within 0.5 points of "
        f"the reference's converged mean in at most 10 training minutes): "
        f"{accuracy_cell(res, 'reference')}.",
        "",
    ]


def utilisation_table(res: dict) -> list[str]:
    """The step's phases against this machine's peaks, per variant, and the scheduling."""
    peaks = (
        f"peaks here: matmul fp32 {res['peak/matmul_fp32_gflops']:.0f}, bf16 "
        f"{res['peak/matmul_bf16_gflops']:.0f} GFLOP/s; 3x3 conv fp32 "
        f"{res['peak/conv_fp32_gflops']:.0f}, bf16 {res['peak/conv_bf16_gflops']:.0f} GFLOP/s; "
        f"copy {res['peak/copy_gbps']:.1f} GB/s"
    )
    cpu = f" on {res['cpu/model']} ({res['cpu/flags']})" if "cpu/model" in res else ""
    lines = [
        "",
        f"Training step of the default job (quick) by phase{cpu}; {peaks}. FLOPs: forward "
        f"{res['util/forward_gflop']:.1f}, backward {res['util/backward_gflop']:.1f} GFLOP; "
        f"the optimiser moves {res['util/optimizer_mbytes']:.0f} MB.",
        "",
        "| variant | forward s (of fp32 / bf16 peak) | backward s (of fp32 / bf16 peak) "
        "| optimiser s (of copy bandwidth) | step s | step / fp32 | step of bf16 peak |",
        "|---|---|---|---|---|---|---|",
    ]
    for name in UTILISATION_VARIANTS:
        u = {k.split("/")[-1]: v for k, v in res.items() if k.startswith(f"util/{name}/")}
        if "skipped" in u:
            lines.append(f"| {name} | {u['skipped']} | | | | | |")
            continue
        lines.append(
            f"| {name} | {u['forward_s']:.3f} ({u['forward_of_fp32_peak']:.0%} / "
            f"{u['forward_of_bf16_peak']:.0%}) | {u['backward_s']:.3f} "
            f"({u['backward_of_fp32_peak']:.0%} / {u['backward_of_bf16_peak']:.0%}) "
            f"| {u['optimizer_s']:.3f} ({u['optimizer_of_copy_bw']:.0%}) | {u['step_s']:.3f} "
            f"| {u['step_vs_fp32']:.2f}x | {u['step_of_bf16_peak']:.0%} |"
        )
    lines += [
        "",
        f"Scheduling: one run on {res['schedule/threads']} threads "
        f"{res['schedule/one_run_step_s']:.2f} s per step; two runs side by side on half the "
        f"threads each {res['schedule/pair_step_s']:.2f} s per step: matrix throughput "
        f"{res['schedule/pair_throughput_vs_one']:.2f}x of one run at a time (> 1: run two).",
    ]
    return lines
