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

from bevlab.data.encodings import write_png
from bevlab.world.rigs import VSSIM_VIEWPOINTS
from bevlab.world.sequence import render_sequence
from bevlab.world.spec import DatasetSpec
from bevlab.world.town import Town


def class_colours(n: int) -> np.ndarray:
    """(n + 1, 3) uint8 distinct colours; the last row (ignore) is black."""
    rng = np.random.RandomState(7)
    cols = (rng.rand(n, 3) * 200 + 40).astype(np.uint8)
    return np.concatenate([cols, np.zeros((1, 3), np.uint8)])


def colour_ids(ids: np.ndarray, n: int) -> np.ndarray:
    pal = class_colours(n)
    return pal[np.where(ids >= n, n, ids)]


def bev_image(
    bev: torch.Tensor, valid: torch.Tensor, n: int, multilabel: bool, size: int
) -> np.ndarray:
    """RGB (size, size, 3) of a BEV label, forward up."""
    if multilabel:  # show the last set class (objects are drawn over layout)
        idx = torch.arange(1, n + 1)[:, None, None]
        ids = (bev.long() * idx).max(0).values - 1
        ids = torch.where(ids < 0, torch.full_like(ids, n), ids)
    else:
        ids = bev.long()
    img = colour_ids(ids.numpy(), n) * valid.numpy()[..., None]
    return np.array(Image.fromarray(img[::-1].astype(np.uint8)).resize((size, size), Image.NEAREST))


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
