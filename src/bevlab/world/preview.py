"""Contact sheet of the world: ``python -m bevlab.world.preview [--out PNG] [--scheme S] [--rigs ...]``.

One row per rig: RGB, z-depth, PV semantics, pseudolabels, BEV ground truth (forward up,
invalid cells black, occluded cells dimmed for schemes with an occlusion class).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch
from PIL import Image

from bevlab.formats.encodings import write_png
from bevlab.visualise import bev_image, colour_ids
from bevlab.world.rigs import VSSIM_VIEWPOINTS
from bevlab.world.sequence import render_sequence
from bevlab.world.spec import DatasetSpec
from bevlab.world.town import Town


def contact_sheet(
    scheme: str, rigs: list[str], seed: int = 0, width: int = 192, height: int = 108
) -> np.ndarray:
    rows = []
    for i, rig in enumerate(rigs):
        spec = DatasetSpec.from_dict(
            {
                "scheme": scheme,
                "rig": rig,
                "width": width,
                "height": height,
                "frames": 2,
                "seed": seed,
            }
        )
        town = Town.generate(spec.town_seed("train", i), spec.world)
        f = render_sequence(spec, town, 0, "preview").frames[1]
        sch = spec.label_scheme()
        npv = len(sch.pv_classes)
        depth = (np.clip(f.depth.numpy() / 60.0, 0, 1) * 255).astype(np.uint8)
        cells = [
            f.rgb.numpy(),
            np.stack([255 - depth] * 3, -1) * (f.depth.numpy() > 0)[..., None],
            colour_ids(f.semantics.numpy(), npv),
            colour_ids(f.pseudo.numpy(), npv),
            bev_image(f.bev, f.bev_valid, sch.num_classes, sch.multilabel, height),
        ]
        rows.append(np.concatenate(cells, axis=1).astype(np.uint8))
    w = max(r.shape[1] for r in rows)
    rows = [np.pad(r, ((0, 2), (0, w - r.shape[1]), (0, 0))) for r in rows]
    return np.concatenate(rows, axis=0)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="outputs/preview.png")
    p.add_argument("--scheme", default="vssim", choices=["nuscenes", "kitti360", "vssim"])
    p.add_argument(
        "--rigs",
        nargs="+",
        default=list(VSSIM_VIEWPOINTS[:1])
        + ["vssim_pitch_p10", "vssim_roll_p5", "nuscenes_front", "kitti360_front"],
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--scale", type=int, default=2)
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    sheet = contact_sheet(a.scheme, a.rigs, a.seed)
    if a.scale > 1:
        sheet = np.array(
            Image.fromarray(sheet).resize(
                (sheet.shape[1] * a.scale, sheet.shape[0] * a.scale), Image.NEAREST
            )
        )
    write_png(Path(a.out), sheet)
    print(
        f"contact sheet: {a.out} ({len(a.rigs)} rigs; columns: RGB, depth, PV semantics, pseudolabels, BEV)"
    )


if __name__ == "__main__":
    main()
