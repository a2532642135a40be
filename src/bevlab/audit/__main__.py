"""``python -m bevlab.audit [overrides]`` (``make audit ARGS=...``): the supervision audit of
a training config (conf/audit.yaml composes conf/train.yaml; e.g. ``dataset=...
+experiment=... profile=... audit.samples=96``); writes ``reports/audit/<name>/``."""

from __future__ import annotations

import sys
from pathlib import Path

from bevlab.cli import user_errors_in_one_line
from bevlab.config import compose_config


@user_errors_in_one_line("audit")
def main(argv: list[str]) -> int:
    from bevlab.audit.job import run_audit
    from bevlab.audit.report import write_audit
    from bevlab.jobs import configure_process

    cfg = compose_config("audit", argv)
    configure_process(cfg.trainer)
    name = cfg.audit.name or f"{cfg.dataset.name}-{cfg.experiment}-{cfg.profile.name}"
    out = Path(cfg.paths.root_dir) / "reports" / "audit" / name
    res = run_audit(cfg, out, progress=bool(cfg.audit.progress))
    js, md = write_audit(res, out)
    s = res["summary"]
    fmt = lambda v: "-" if v is None else f"{100 * v:.1f}"  # noqa: E731
    print(
        f"audit: {res['samples']} samples: true BEV vs training PV labels IoU layout "
        f"{fmt(s['layout_iou'])} / objects {fmt(s['objects_iou'])}; loss optimum mIoU "
        f"{fmt(s['optimum_miou'])} (objects {fmt(s['optimum_objects_miou'])}); written {md}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
