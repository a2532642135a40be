"""RGB appearance of ray hits: per-class albedo varied per town and instance, procedural
texture, Lambert shading by the surface normal, distance haze and a sky gradient.

Colours are linear floats in [0, 1]; ``shade`` returns (N, 3).
"""

from __future__ import annotations

import torch

from bevlab.world.materials import MATERIALS, M
from bevlab.world.raycast import Hits
from bevlab.world.town import Town

BASE = {
    "sky": (0.55, 0.68, 0.88),
    "road": (0.30, 0.30, 0.32),
    "crossing": (0.30, 0.30, 0.32),
    "sidewalk": (0.62, 0.60, 0.56),
    "carpark": (0.38, 0.37, 0.35),
    "terrain": (0.40, 0.48, 0.24),
    "vegetation": (0.17, 0.38, 0.13),
    "building": (0.66, 0.58, 0.48),
    "wall": (0.56, 0.52, 0.47),
    "fence": (0.46, 0.40, 0.33),
    "car": (0.5, 0.5, 0.5),
    "truck": (0.75, 0.75, 0.72),
    "bus": (0.75, 0.2, 0.15),
    "trailer": (0.82, 0.82, 0.8),
    "construction_vehicle": (0.9, 0.62, 0.1),
    "pedestrian": (0.35, 0.3, 0.4),
    "motorcycle": (0.15, 0.15, 0.18),
    "bicycle": (0.3, 0.45, 0.6),
    "traffic_cone": (0.95, 0.4, 0.05),
    "barrier": (0.85, 0.82, 0.78),
}
# materials whose colour differs per instance (cars come in many colours)
PER_INSTANCE = {
    "car": 0.45,
    "truck": 0.25,
    "bus": 0.35,
    "building": 0.22,
    "pedestrian": 0.35,
    "motorcycle": 0.2,
    "bicycle": 0.3,
    "wall": 0.1,
    "trailer": 0.15,
}
HAZE = torch.tensor([0.72, 0.76, 0.82])


def _hash01(x: torch.Tensor, salt: int) -> torch.Tensor:
    """Deterministic pseudo-random floats in [0, 1) from integer tensors."""
    h = (x.long() * 2654435761 + salt * 40503) % 4294967296
    h = (h ^ (h >> 13)) * 1274126177 % 4294967296
    return (h % 100003).float() / 100003.0


def palette(town: Town) -> torch.Tensor:
    """(n_materials, 3) albedo of each material in this town."""
    base = torch.tensor([BASE[m] for m in MATERIALS])
    seed = town.style["seed"]
    if seed == 0 and not town.cfg.appearance.town_variation:
        return base
    ids = torch.arange(len(MATERIALS))
    jitter = torch.stack([_hash01(ids, seed * 3 + k) for k in range(3)], 1) - 0.5
    return (base * (1 + 0.35 * jitter) + 0.04 * (jitter.mean(1, keepdim=True))).clamp(0.02, 0.98)


def shade(town: Town, hits: Hits, box_z: torch.Tensor, frame_seed: int) -> torch.Tensor:
    """RGB (N, 3) of the ray hits.

    ``box_z`` (max_instance + 1, 2) gives (base z, height) of each box instance, used for
    windows of buildings and vehicles.
    """
    style = town.style
    dirs = hits.dirs
    cfg = town.cfg.appearance
    pal = palette(town)
    mat = hits.material
    albedo = pal[mat]
    inst = hits.instance
    for name, amount in PER_INSTANCE.items():
        sel = mat == M[name]
        if sel.any():
            v = torch.stack([_hash01(inst[sel], style["seed"] * 7 + k) for k in range(3)], 1)
            if name == "car":  # cars: many hues, also near-white and near-black ones
                grey = _hash01(inst[sel], style["seed"] + 99)[:, None]
                col = torch.where(grey < 0.45, grey.expand(-1, 3) * 1.9 + 0.05, v)
                albedo[sel] = col.clamp(0.03, 0.95)
            else:
                albedo[sel] = (albedo[sel] * (1 + amount * (v - 0.5) * 2)).clamp(0.02, 0.98)
    p = hits.point
    # painted markings
    paint = torch.zeros_like(mat, dtype=torch.bool)
    ground = (mat == M["road"]) | (mat == M["crossing"])
    if ground.any():
        paint[ground] = town.paint_at(p[ground, :2])
    albedo = torch.where(paint[:, None], torch.tensor([0.85, 0.85, 0.82]), albedo)
    # windows on building facades and the glass band of vehicles
    vertical = hits.normal[:, 2].abs() < 0.5
    zb = box_z[inst.clamp(max=box_z.shape[0] - 1)]
    rel_z = p[:, 2] - zb[:, 0]
    along = p[:, 0] * -hits.normal[:, 1] + p[:, 1] * hits.normal[:, 0]
    win_b = (
        (mat == M["building"])
        & vertical
        & ((along / 3.0) % 1.0 < 0.55)
        & ((rel_z / 3.2) % 1.0 > 0.4)
        & ((rel_z / 3.2) % 1.0 < 0.8)
    )
    vehicle = (mat == M["car"]) | (mat == M["bus"]) | (mat == M["truck"])
    win_v = vehicle & (rel_z > 0.62 * zb[:, 1]) & (rel_z < 0.92 * zb[:, 1])
    albedo = torch.where((win_b | win_v)[:, None], torch.tensor([0.16, 0.2, 0.25]), albedo)
    # texture: a few oriented sinusoids in world coordinates plus fine per-pixel grain
    g = torch.Generator().manual_seed(frame_seed)
    tex = torch.zeros(len(mat))
    for k in range(4):
        f = 0.7 * (k + 1) * 1.9
        ang = _hash01(torch.tensor(k), style["seed"]).item() * 6.283
        tex = tex + torch.sin(
            f * (p[:, 0] * torch.cos(torch.tensor(ang)) + p[:, 1] * torch.sin(torch.tensor(ang)))
            + p[:, 2] * f * 0.7
            + k
        )
    tex = tex / 4 + 0.6 * torch.randn(len(mat), generator=g)
    albedo = albedo * (1 + cfg.texture * tex[:, None])
    # light: ambient + sun
    az, el = style["sun_azimuth"], style["sun_elevation"]
    sun = torch.tensor(
        [
            torch.cos(torch.tensor(el)) * torch.cos(torch.tensor(az)),
            torch.cos(torch.tensor(el)) * torch.sin(torch.tensor(az)),
            torch.sin(torch.tensor(el)),
        ]
    )
    lambert = (hits.normal @ sun).clamp(min=0)
    rgb = albedo * (0.42 + 0.62 * lambert)[:, None] * style["exposure"]
    # haze by distance, sky by elevation
    dist = hits.t.clamp(max=1e4) * dirs.norm(dim=1)
    fog = 1 - torch.exp(-dist / (cfg.haze_distance / style["haze"]))
    rgb = rgb * (1 - fog[:, None]) + HAZE * fog[:, None]
    elev = (dirs[:, 2] / dirs.norm(dim=1)).clamp(-1, 1)
    sky = HAZE + (pal[M["sky"]] - HAZE) * elev.clamp(min=0).sqrt()[:, None]
    rgb = torch.where((mat == M["sky"])[:, None], sky, rgb)
    return rgb.clamp(0, 1)
