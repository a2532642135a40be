"""Procedural towns: road network, ground layout raster, height field, solids and agents.

Frame: the town's world frame is metric, x east, y north, z up, centred on the town.
A town is generated from a seed alone (``Town.generate``); everything in it is a tensor.

Layout raster: ``material`` (Hr, Wr) uint8 material ids of the ground, ``paint`` (Hr, Wr)
bool (lane markings and zebra stripes, appearance only), ``height`` (Hr, Wr) float32
local height offsets (camber, kerbs) added to the analytic town-wide height field.
Row r, column c of the raster covers x = x0 + (c + 0.5) res, y = y0 + (r + 0.5) res.

Solids: oriented boxes ``(cx, cy, z0, yaw, length, width, height)`` (z0 = base height,
yaw about +z from +x; length along the heading) and spheres ``(cx, cy, cz, r)`` (tree
crowns), each with a material id and an instance id (> 0, unique in the town).
Agents (moving objects) follow a road polyline: position(t) = road(s0 + v t) + lateral.

One module of about 800 lines by design: ``_TownBuilder``'s steps (roads, raster, carparks,
markings, heights, buildings, trees, vehicles, agents) draw from one random stream in a
fixed order, which the world's cache key and the golden town digests pin; split across
modules they would still be one sequence.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from bevlab.world.config import WorldConfig
from bevlab.world.materials import OBJECT_SIZES, M
from bevlab.world.mix import check as check_mix
from bevlab.world.mix import per_car
from bevlab.world.mix import weights as mix_weights

# the classes each placement process draws, and the v2 mix's weights for them
PARKED = ["car", "truck", "trailer", "bus", "motorcycle", "bicycle"]
PARKED_V2 = [0.78, 0.06, 0.05, 0.02, 0.05, 0.04]
CARPARK = ["car", "truck"]
CARPARK_V2 = [0.93, 0.07]
MOVING = ["car", "truck", "bus", "motorcycle", "bicycle", "construction_vehicle"]
MOVING_V2 = [0.74, 0.08, 0.06, 0.05, 0.04, 0.03]


@dataclass
class Road:
    """A road centreline polyline (P, 2) with its cumulative arc length (P,), metres."""

    points: torch.Tensor
    arc: torch.Tensor
    lanes: int  # lanes per direction
    parking: float  # width (m) of the parking strip on each side (0: none)
    sidewalk: float

    LANE = 3.25  # lane width (m)

    @property
    def half_width(self) -> float:
        return self.lanes * self.LANE + self.parking

    def lane_lateral(self, lane: int, direction: float) -> float:
        """Lateral offset (m) of lane ``lane`` (0 = next to the centre line) for traffic
        moving along (+1) or against (-1) the arc, right-hand traffic."""
        return -direction * (lane + 0.5) * self.LANE

    def at(self, s: torch.Tensor, lateral: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Positions (..., 2) and headings (...,) at arc length s (...,) and lateral offset
        (left positive, metres); s is clamped to the polyline."""
        s = s.clamp(0.0, float(self.arc[-1]) - 1e-4)
        i = torch.searchsorted(self.arc, s, right=True).clamp(1, len(self.arc) - 1) - 1
        p0, p1 = self.points[i], self.points[i + 1]
        seg = p1 - p0
        seg_len = seg.norm(dim=-1).clamp(min=1e-6)
        tangent = seg / seg_len[..., None]
        frac = ((s - self.arc[i]) / seg_len)[..., None]
        normal = torch.stack([-tangent[..., 1], tangent[..., 0]], dim=-1)
        pos = p0 + frac * seg + lateral[..., None] * normal
        return pos, torch.atan2(tangent[..., 1], tangent[..., 0])

    @property
    def length(self) -> float:
        return float(self.arc[-1])


@dataclass
class Agents:
    """Objects that move along roads: per agent (Na,) tensors; sizes (Na, 3) = (ln, w, h)."""

    road: torch.Tensor
    s0: torch.Tensor
    lateral: torch.Tensor
    speed: torch.Tensor  # m/s along the road's arc (negative: against it)
    size: torch.Tensor
    material: torch.Tensor
    instance: torch.Tensor

    def __len__(self) -> int:
        return len(self.road)

    def subset(self, keep: torch.Tensor) -> Agents:
        """The agents selected by the boolean mask ``keep`` (Na,)."""
        return Agents(
            self.road[keep],
            self.s0[keep],
            self.lateral[keep],
            self.speed[keep],
            self.size[keep],
            self.material[keep],
            self.instance[keep],
        )


@dataclass
class Town:
    """One procedural town (see module docstring for frames and layouts)."""

    seed: int
    cfg: WorldConfig
    x0: float
    y0: float
    res: float
    material: torch.Tensor
    paint: torch.Tensor
    height: torch.Tensor
    edge: torch.Tensor  # (Hr, Wr) distance (m) to the nearest road edge (< 0 on roads)
    roads: list[Road]
    boxes: torch.Tensor  # (Nb, 7) static boxes
    box_material: torch.Tensor
    box_instance: torch.Tensor
    spheres: torch.Tensor  # (Ns, 4)
    sphere_material: torch.Tensor
    sphere_instance: torch.Tensor
    agents: Agents
    hills: torch.Tensor  # (4, 4) rows (amplitude, kx, ky, phase) of the height field
    grade: torch.Tensor  # (2,) town-wide slope (dz/dx, dz/dy)
    style: dict

    # ------------------------------------------------------------------ lookups
    def _index(self, xy: torch.Tensor) -> torch.Tensor:
        Hr, Wr = self.material.shape
        c = ((xy[..., 0] - self.x0) / self.res).floor().long().clamp(0, Wr - 1)
        r = ((xy[..., 1] - self.y0) / self.res).floor().long().clamp(0, Hr - 1)
        return r * Wr + c

    def material_at(self, xy: torch.Tensor) -> torch.Tensor:
        """Ground material ids (...,) at world points (..., 2)."""
        return self.material.flatten()[self._index(xy)]

    def paint_at(self, xy: torch.Tensor) -> torch.Tensor:
        return self.paint.flatten()[self._index(xy)]

    def edge_at(self, xy: torch.Tensor) -> torch.Tensor:
        return self.edge.flatten()[self._index(xy)]

    def ground_height(self, xy: torch.Tensor) -> torch.Tensor:
        """Ground height z (...,) metres at world points (..., 2): hills + grade + local offsets."""
        return self.smooth_height(xy) + self.height.flatten()[self._index(xy)]

    def smooth_height(self, xy: torch.Tensor) -> torch.Tensor:
        """The town-wide smooth part of the height field (no kerbs or camber), (...,)."""
        z = xy[..., 0] * self.grade[0] + xy[..., 1] * self.grade[1]
        for a, kx, ky, ph in self.hills.tolist():
            z = z + a * torch.sin(kx * xy[..., 0] + ky * xy[..., 1] + ph)
        return z

    def height_gradient(self, xy: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(dz/dx, dz/dy) (...,) of the smooth height field at world points (..., 2)."""
        gx = torch.full_like(xy[..., 0], float(self.grade[0]))
        gy = torch.full_like(xy[..., 0], float(self.grade[1]))
        for a, kx, ky, ph in self.hills.tolist():
            c = a * torch.cos(kx * xy[..., 0] + ky * xy[..., 1] + ph)
            gx, gy = gx + kx * c, gy + ky * c
        return gx, gy

    # ------------------------------------------------------------------ solids at a time
    def solids_at(self, t: float) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """All boxes (N, 7), materials (N,) and instance ids (N,) at time t (seconds)."""
        a = self.agents
        if len(a) == 0:
            return self.boxes, self.box_material, self.box_instance
        speed = a.speed if self.cfg.objects.moving else torch.zeros_like(a.speed)
        pos = torch.zeros(len(a), 2)
        yaw = torch.zeros(len(a))
        for r in a.road.unique().tolist():
            sel = a.road == r
            p, h = self.roads[r].at(a.s0[sel] + speed[sel] * t, a.lateral[sel])
            pos[sel] = p
            yaw[sel] = torch.where(a.speed[sel] < 0, h + math.pi, h)
        z0 = self.ground_height(pos)
        boxes = torch.cat([pos, z0[:, None], yaw[:, None], a.size], dim=1)
        return (
            torch.cat([self.boxes, boxes]),
            torch.cat([self.box_material, a.material]),
            torch.cat([self.box_instance, a.instance]),
        )

    # ------------------------------------------------------------------ generation
    @classmethod
    def generate(cls, seed: int, cfg: WorldConfig | None = None) -> Town:
        """A town from its seed and the world config (deterministic)."""
        return _TownBuilder(seed, cfg or WorldConfig()).build()


class _TownBuilder:
    def __init__(self, seed: int, cfg: WorldConfig):
        self.seed, self.cfg = seed, cfg
        self.g = torch.Generator().manual_seed(seed)
        half = cfg.town_size / 2
        self.x0 = self.y0 = -half
        self.res = cfg.raster_resolution
        n = round(cfg.town_size / self.res)
        self.shape = (n, n)
        self.boxes: list[list[float]] = []
        self.box_mat: list[int] = []
        self.spheres: list[list[float]] = []
        self.sphere_mat: list[int] = []
        self.next_instance = 1

    # random helpers
    def u(self, a: float = 0.0, b: float = 1.0) -> float:
        return a + (b - a) * torch.rand((), generator=self.g).item()

    def n(self, sigma: float = 1.0) -> float:
        return sigma * torch.randn((), generator=self.g).item()

    def chance(self, p: float) -> bool:
        return self.u() < p

    def choice(self, options, weights=None):
        w = torch.tensor(
            weights if weights is not None else [1.0] * len(options), dtype=torch.float
        )
        return options[torch.multinomial(w, 1, generator=self.g).item()]

    def build(self) -> Town:
        cfg = self.cfg
        check_mix(cfg.objects.mix)
        self.roads = self._roads()
        self._rasterise()
        self._carparks()
        self._markings()
        self._heights()
        hills, grade = self._height_field()
        self.town = Town(
            seed=self.seed,
            cfg=cfg,
            x0=self.x0,
            y0=self.y0,
            res=self.res,
            material=self.material,
            paint=self.paint,
            height=self.height_off,
            edge=self.edge,
            roads=self.roads,
            boxes=torch.zeros(0, 7),
            box_material=torch.zeros(0, dtype=torch.long),
            box_instance=torch.zeros(0, dtype=torch.long),
            spheres=torch.zeros(0, 4),
            sphere_material=torch.zeros(0, dtype=torch.long),
            sphere_instance=torch.zeros(0, dtype=torch.long),
            agents=None,
            hills=hills,
            grade=grade,
            style=self._style(),
        )
        self.occupied = torch.zeros(self.shape, dtype=torch.bool)
        self._buildings_and_walls()
        self._trees()
        self._parked_vehicles()
        self._roadworks()
        agents = self._agents()
        if cfg.objects.mix == "nuscenes":
            agents = self._nuscenes_ratios(agents)
        t = self.town
        t.boxes = torch.tensor(self.boxes, dtype=torch.float32).reshape(-1, 7)
        t.box_material = torch.tensor(self.box_mat, dtype=torch.long)
        t.box_instance = torch.arange(1, len(self.boxes) + 1, dtype=torch.long)
        t.spheres = torch.tensor(self.spheres, dtype=torch.float32).reshape(-1, 4)
        t.sphere_material = torch.tensor(self.sphere_mat, dtype=torch.long)
        t.sphere_instance = torch.arange(
            len(self.boxes) + 1, len(self.boxes) + len(self.spheres) + 1
        )
        offset = len(self.boxes) + len(self.spheres)
        agents.instance = agents.instance + offset
        t.agents = agents
        return t

    # ---------------------------------------------------------------- roads
    def _roads(self) -> list[Road]:
        half = self.cfg.town_size / 2
        step = 3.0
        roads = []
        # main road: a smooth curve across the town, straight stretches and bends
        y = self.u(-0.3, 0.3) * half
        heading = self.n(0.15)
        pts = [(-half - 10.0, y)]
        curvature, left = 0.0, 0
        while abs(pts[-1][0]) <= half + 10 and abs(pts[-1][1]) <= half + 10:
            if left <= 0:
                curvature = 0.0 if self.chance(0.5) else self.u(-1 / 60, 1 / 60)
                left = int(self.u(10, 30))
            heading += curvature * step
            heading = max(-0.9, min(0.9, heading))
            x, y = pts[-1]
            pts.append((x + step * math.cos(heading), y + step * math.sin(heading)))
            left -= 1
        roads.append(
            self._road(pts, self.choice([1, 2], [0.6, 0.4]), self._parking(), self.u(2.0, 4.0))
        )
        main = roads[0]
        # cross roads: straight, through points of the main road, spaced apart
        n_cross = self.choice([1, 2, 3], [0.3, 0.45, 0.25])
        s_cands = torch.linspace(50, main.length - 50, 12)
        chosen: list[float] = []
        for s in s_cands[torch.randperm(len(s_cands), generator=self.g)].tolist():
            if len(chosen) == n_cross:
                break
            if all(abs(s - c) > 60 for c in chosen):
                chosen.append(s)
        for s in sorted(chosen):
            p, h = main.at(torch.tensor(s), torch.tensor(0.0))
            ang = float(h) + math.pi / 2 + self.n(0.25)
            d = torch.tensor([math.cos(ang), math.sin(ang)])
            ts = torch.arange(-1.5 * half, 1.5 * half, step)
            line = p[None] + ts[:, None] * d[None]
            keep = (line.abs() <= half + 10).all(dim=1)
            if self.chance(0.3):  # T-junction: only one side
                keep &= ts >= 0 if self.chance(0.5) else ts <= 0
            line = line[keep]
            if len(line) > 5:
                roads.append(
                    self._road(
                        line.tolist(),
                        self.choice([1, 2], [0.75, 0.25]),
                        self._parking(),
                        self.u(1.8, 3.5),
                    )
                )
        self.intersections = [(0, i, s) for i, s in zip(range(1, len(roads)), sorted(chosen))]
        return roads

    def _parking(self) -> float:
        return 2.3 if self.chance(0.6 * min(1.0, self.cfg.objects.parked_density)) else 0.0

    @staticmethod
    def _road(pts, lanes: int, parking: float, sidewalk: float) -> Road:
        p = torch.tensor(pts, dtype=torch.float32)
        arc = torch.cat([torch.zeros(1), (p[1:] - p[:-1]).norm(dim=1).cumsum(0)])
        return Road(p, arc, lanes, parking, sidewalk)

    # ---------------------------------------------------------------- layout raster
    def _cell_xy(self, r0: int, r1: int, c0: int, c1: int) -> torch.Tensor:
        ys = self.y0 + (torch.arange(r0, r1) + 0.5) * self.res
        xs = self.x0 + (torch.arange(c0, c1) + 0.5) * self.res
        yy, xx = torch.meshgrid(ys, xs, indexing="ij")
        return torch.stack([xx, yy], dim=-1)

    def _rasterise(self) -> None:
        """Per cell: distance to the nearest road edge, and lateral/arc/road id of that road."""
        H, W = self.shape
        self.edge = torch.full(self.shape, 1e4)
        self.lat = torch.zeros(self.shape)
        self.arc = torch.zeros(self.shape)
        self.road_id = torch.full(self.shape, -1, dtype=torch.long)
        self.on_roads = torch.zeros(
            self.shape, dtype=torch.int8
        )  # how many road surfaces cover a cell
        for k, road in enumerate(self.roads):
            reach = road.half_width + road.sidewalk + 20.0
            best = torch.full(self.shape, 1e4)
            for i in range(len(road.points) - 1):
                a, b = road.points[i], road.points[i + 1]
                lo = torch.minimum(a, b) - reach
                hi = torch.maximum(a, b) + reach
                c0 = max(0, int((lo[0] - self.x0) / self.res))
                c1 = min(W, int((hi[0] - self.x0) / self.res) + 1)
                r0 = max(0, int((lo[1] - self.y0) / self.res))
                r1 = min(H, int((hi[1] - self.y0) / self.res) + 1)
                if c0 >= c1 or r0 >= r1:
                    continue
                xy = self._cell_xy(r0, r1, c0, c1)
                ab = b - a
                L = ab.norm().clamp(min=1e-6)
                tan = ab / L
                rel = xy - a
                along = (rel @ tan).clamp(0, float(L))
                lat = rel[..., 1] * tan[0] - rel[..., 0] * tan[1]
                dist = (rel - along[..., None] * tan).norm(dim=-1)
                sub = best[r0:r1, c0:c1]
                closer = dist < sub
                sub[closer] = dist[closer]
                e = dist - road.half_width
                esub = self.edge[r0:r1, c0:c1]
                upd = closer & (e < esub)
                # keep the road that is nearest by edge distance
                esub[upd] = e[upd]
                self.lat[r0:r1, c0:c1][upd] = torch.sign(lat[upd]) * dist[upd]
                self.arc[r0:r1, c0:c1][upd] = float(road.arc[i]) + along[upd]
                self.road_id[r0:r1, c0:c1][upd] = k
            self.on_roads += (best < road.half_width).to(torch.int8)
        sidewalk = torch.zeros(self.shape)
        for k, road in enumerate(self.roads):
            sidewalk[self.road_id == k] = road.sidewalk
        self.sidewalk_w = sidewalk
        mat = torch.full(self.shape, M["terrain"], dtype=torch.uint8)
        mat[(self.edge >= 0) & (self.edge < sidewalk)] = M["sidewalk"]
        mat[self.edge < 0] = M["road"]
        self.material = mat

    def _carparks(self) -> None:
        main = self.roads[0]
        self.carpark_areas = []
        for _ in range(self.choice([0, 1, 2], [0.25, 0.5, 0.25])):
            s0 = self.u(20, max(21.0, main.length - 60))
            length, depth = self.u(20, 40), self.u(12, 18)
            side = 1.0 if self.chance(0.5) else -1.0
            lat0 = main.half_width + main.sidewalk
            sel = (
                (self.road_id == 0)
                & (self.arc >= s0)
                & (self.arc <= s0 + length)
                & (self.lat * side >= lat0)
                & (self.lat * side <= lat0 + depth)
                & (self.material == M["terrain"])
            )
            if sel.sum() > 100:
                self.material[sel] = M["carpark"]
                self.carpark_areas.append((s0, length, side, lat0, depth))

    def _markings(self) -> None:
        self.paint = torch.zeros(self.shape, dtype=torch.bool)
        on_road = self.material == M["road"]
        single = on_road & (self.on_roads <= 1)
        hw = torch.zeros(self.shape)
        for k, road in enumerate(self.roads):
            hw[self.road_id == k] = road.half_width
        centre = (self.lat.abs() < 0.08) & ((self.arc % 9.0) < 3.0)
        edge_line = (self.lat.abs() - (hw - 0.3)).abs() < 0.08
        self.paint |= single & (centre | edge_line)
        # zebra crossings on every road just outside each intersection
        self.crossing = torch.zeros(self.shape, dtype=torch.bool)
        for a, b, s in self.intersections:
            p, _ = self.roads[a].at(torch.tensor(s), torch.tensor(0.0))
            for k, other in ((a, b), (b, a)):
                road = self.roads[k]
                d = (road.points - p).norm(dim=1)
                s_k = float(road.arc[d.argmin()])
                gap = self.roads[other].half_width + self.roads[other].sidewalk + 0.5
                for sign in (-1.0, 1.0):
                    lo, hi = sorted((s_k + sign * gap, s_k + sign * (gap + 3.0)))
                    sel = (self.road_id == k) & (self.arc >= lo) & (self.arc <= hi) & on_road
                    self.crossing |= sel
        self.material[self.crossing] = M["crossing"]
        self.paint[self.crossing] = (self.lat[self.crossing] % 1.0) < 0.5

    def _heights(self) -> None:
        g = self.cfg.ground
        h = torch.zeros(self.shape)
        hw = torch.zeros(self.shape)
        for k, road in enumerate(self.roads):
            hw[self.road_id == k] = road.half_width
        road = (self.material == M["road"]) | (self.material == M["crossing"])
        lat = self.lat.abs().clamp(max=hw)
        h[road] = -g.camber * lat[road] ** 2 / (2 * hw[road].clamp(min=1e-3))
        edge_level = -g.camber * hw / 2
        kerbed = ~road
        h[kerbed] = edge_level[kerbed] + g.kerb
        h[self.material == M["carpark"]] = (edge_level + g.kerb)[self.material == M["carpark"]]
        self.height_off = h

    def _height_field(self) -> tuple[torch.Tensor, torch.Tensor]:
        g = self.cfg.ground
        grade = torch.tensor([self.n(g.slope), self.n(g.slope)])
        hills = []
        for _ in range(4):
            lam = self.u(80, 220)
            ang = self.u(0, 2 * math.pi)
            k = 2 * math.pi / lam
            hills.append(
                [
                    g.undulation * self.u(0.3, 1.0) / 2,
                    k * math.cos(ang),
                    k * math.sin(ang),
                    self.u(0, 6.283),
                ]
            )
        return torch.tensor(hills), grade

    def _style(self) -> dict:
        """Per-town appearance parameters (appearance.py reads them)."""
        vary = self.cfg.appearance.town_variation
        return {
            "seed": self.seed if vary else 0,
            "sun_azimuth": self.u(0, 2 * math.pi) if vary else 0.8,
            "sun_elevation": self.u(0.35, 1.2) if vary else 0.8,
            "exposure": self.u(0.8, 1.15) if vary else 1.0,
            "haze": self.u(0.6, 1.6) if vary else 1.0,
        }

    # ---------------------------------------------------------------- placement helpers
    def _footprint_points(self, cx, cy, yaw, ln, w) -> torch.Tensor:
        u = torch.tensor([-0.5, 0.0, 0.5])
        uu, vv = torch.meshgrid(u * ln, u * w, indexing="ij")
        c, s = math.cos(yaw), math.sin(yaw)
        x = cx + uu * c - vv * s
        y = cy + uu * s + vv * c
        return torch.stack([x.flatten(), y.flatten()], dim=-1)

    def _free(self, pts: torch.Tensor, min_edge: float) -> bool:
        half = self.cfg.town_size / 2
        if (pts.abs() > half - 1).any():
            return False
        t = self.town
        idx = t._index(pts)
        if (t.edge.flatten()[idx] < min_edge).any():
            return False
        if (t.material.flatten()[idx] == M["carpark"]).any():
            return False
        return not self.occupied.flatten()[idx].any()

    def _occupy(self, cx, cy, yaw, ln, w) -> None:
        r = 0.5 * math.hypot(ln, w) + self.res
        H, W = self.shape
        c0 = max(0, int((cx - r - self.x0) / self.res))
        c1 = min(W, int((cx + r - self.x0) / self.res) + 1)
        r0 = max(0, int((cy - r - self.y0) / self.res))
        r1 = min(H, int((cy + r - self.y0) / self.res) + 1)
        if c0 >= c1 or r0 >= r1:
            return
        xy = self._cell_xy(r0, r1, c0, c1) - torch.tensor([cx, cy])
        c, s = math.cos(yaw), math.sin(yaw)
        a = xy[..., 0] * c + xy[..., 1] * s
        b = -xy[..., 0] * s + xy[..., 1] * c
        self.occupied[r0:r1, c0:c1] |= (a.abs() <= ln / 2 + 0.3) & (b.abs() <= w / 2 + 0.3)

    def _add_box(self, material: str, cx, cy, yaw, ln, w, h, sink: float = 0.0) -> None:
        pts = self._footprint_points(cx, cy, yaw, ln, w)
        z0 = float(self.town.ground_height(pts).min()) - sink
        self.boxes.append([cx, cy, z0, yaw, ln, w, h + sink])
        self.box_mat.append(M[material])

    def _size(self, cls: str) -> tuple[float, float, float]:
        (ln, w, h), spread = OBJECT_SIZES[cls]
        f = 1.0 + max(-2.0, min(2.0, self.n())) * spread
        return ln * f, w * (1 + (f - 1) * 0.5), h * (1 + (f - 1) * 0.5)

    # ---------------------------------------------------------------- static structures
    def _buildings_and_walls(self) -> None:
        tall = self.u(0.6, 1.6)
        for road in self.roads:
            for side in (-1.0, 1.0):
                s = self.u(0, 8)
                while s < road.length - 5:
                    if self.chance(0.72):
                        width, depth = self.u(8, 24), self.u(8, 18)
                        setback = self.u(1.0, 6.0)
                        lat = side * (road.half_width + road.sidewalk + setback + depth / 2)
                        p, h = road.at(torch.tensor(s + width / 2), torch.tensor(lat))
                        cx, cy, yaw = float(p[0]), float(p[1]), float(h)
                        pts = self._footprint_points(cx, cy, yaw, width, depth)
                        if self._free(pts, road.sidewalk + 0.8):
                            self._add_box(
                                "building",
                                cx,
                                cy,
                                yaw,
                                width,
                                depth,
                                self.u(4, 20) * tall,
                                sink=0.5,
                            )
                            self._occupy(cx, cy, yaw, width, depth)
                        s += width + self.u(1, 6)
                    else:
                        length = self.u(6, 18)
                        kind = self.choice(["wall", "fence", None], [0.4, 0.4, 0.2])
                        if kind is not None:
                            thick, height = (
                                (0.3, self.u(1.5, 2.6))
                                if kind == "wall"
                                else (0.12, self.u(1.0, 1.6))
                            )
                            lat = side * (road.half_width + road.sidewalk + self.u(0.8, 3.0))
                            p, h = road.at(torch.tensor(s + length / 2), torch.tensor(lat))
                            cx, cy, yaw = float(p[0]), float(p[1]), float(h)
                            pts = self._footprint_points(cx, cy, yaw, length, thick)
                            if self._free(pts, road.sidewalk + 0.3):
                                self._add_box(kind, cx, cy, yaw, length, thick, height, sink=0.3)
                                self._occupy(cx, cy, yaw, length, thick)
                        s += length + self.u(0.5, 3)

    def _trees(self) -> None:
        n = int(self.u(50, 110))
        half = self.cfg.town_size / 2
        for _ in range(n * 3):
            if n <= 0:
                break
            road = self.roads[self.choice(list(range(len(self.roads))))]
            s = self.u(0, road.length)
            side = 1.0 if self.chance(0.5) else -1.0
            lat = side * (road.half_width + road.sidewalk + self.u(0.8, 8.0))
            p, _ = road.at(torch.tensor(s), torch.tensor(lat))
            cx, cy = float(p[0]), float(p[1])
            if abs(cx) > half - 3 or abs(cy) > half - 3:
                continue
            r = self.u(1.3, 3.2)
            pts = self._footprint_points(cx, cy, 0.0, 0.5, 0.5)
            if not self._free(pts, road.sidewalk + 0.4):
                continue
            trunk_h = self.u(1.8, 3.5)
            self._add_box("vegetation", cx, cy, 0.0, 0.35, 0.35, trunk_h + r * 0.5, sink=0.2)
            z = float(self.town.ground_height(torch.tensor([cx, cy])))
            self.spheres.append([cx, cy, z + trunk_h + r, r])
            self.sphere_mat.append(M["vegetation"])
            self._occupy(cx, cy, 0.0, 1.0, 1.0)
            n -= 1
        # hedges: low vegetation boxes along some sidewalks
        for road in self.roads:
            for _ in range(int(self.u(0, 4))):
                s, length = self.u(0, road.length), self.u(4, 12)
                side = 1.0 if self.chance(0.5) else -1.0
                lat = side * (road.half_width + road.sidewalk + 0.6)
                p, h = road.at(torch.tensor(s + length / 2), torch.tensor(lat))
                pts = self._footprint_points(float(p[0]), float(p[1]), float(h), length, 0.8)
                if self._free(pts, road.sidewalk + 0.1):
                    self._add_box(
                        "vegetation",
                        float(p[0]),
                        float(p[1]),
                        float(h),
                        length,
                        0.8,
                        self.u(0.8, 1.4),
                        sink=0.2,
                    )
                    self._occupy(float(p[0]), float(p[1]), float(h), length, 0.8)

    def _parked_vehicles(self) -> None:
        dens = self.cfg.objects.parked_density
        for road in self.roads:
            if road.parking == 0:
                continue
            for side in (-1.0, 1.0):
                s = self.u(0, 10)
                while s < road.length:
                    if self.chance(0.5 * dens):  # a stretch of parked vehicles
                        for _ in range(int(self.u(2, 7))):
                            cls = self.choice(PARKED, self._mix(PARKED, PARKED_V2))
                            ln, w, h = self._size(cls)
                            lat = side * (road.half_width - road.parking / 2)
                            p, hd = road.at(torch.tensor(s + ln / 2), torch.tensor(lat))
                            near_junction = self.town.material_at(p) == M[
                                "crossing"
                            ] or self._near_junction(p)
                            if not near_junction:
                                yaw = float(hd) + (0.0 if side < 0 else math.pi)
                                self._add_box(cls, float(p[0]), float(p[1]), yaw, ln, w, h)
                            s += ln + self.u(0.8, 2.5)
                    s += self.u(10, 40)
        for s0, length, side, lat0, depth in self.carpark_areas:
            main = self.roads[0]
            for row in (lat0 + 3.0, lat0 + depth - 3.0):
                s = s0 + 1.5
                while s < s0 + length - 1.5:
                    if self.chance(0.65):
                        ln, w, h = self._size(self.choice(CARPARK, self._mix(CARPARK, CARPARK_V2)))
                        p, hd = main.at(torch.tensor(s), torch.tensor(side * row))
                        self._add_box(
                            "car" if ln < 6 else "truck",
                            float(p[0]),
                            float(p[1]),
                            float(hd) + math.pi / 2 + self.n(0.05),
                            ln,
                            w,
                            h,
                        )
                    s += 2.7

    def _mix(self, classes: list[str], v2_weights: list[float]) -> list[float]:
        """Draw weights of ``classes``: the v2 mix's, or nuScenes' annotation counts."""
        return v2_weights if self.cfg.objects.mix == "v2" else mix_weights(classes)

    @staticmethod
    def _moving_nuscenes() -> tuple[list[str], list[float]]:
        """Traffic's classes and weights in the nuscenes mix: a drawn trailer comes with
        the truck towing it, so trucks alone are drawn less by as much."""
        classes = [*MOVING, "trailer"]
        w = mix_weights(classes)
        w[MOVING.index("truck")] -= w[-1]
        return classes, w

    def _nuscenes_ratios(self, agents: Agents) -> Agents:
        """Pedestrians thinned, barrier runs (on the kerb) and traffic-cone groups (in the
        road, on roads without parking) added until the town has nuScenes' ratios to its
        cars (``bevlab.world.mix``)."""
        cars = sum(m == M["car"] for m in self.box_mat) + int((agents.material == M["car"]).sum())
        ped = torch.nonzero(agents.material == M["pedestrian"]).flatten()
        excess = len(ped) - round(per_car("pedestrian") * cars)
        keep = torch.ones(len(agents), dtype=torch.bool)
        if excess > 0:
            keep[ped[torch.randperm(len(ped), generator=self.g)[:excess]]] = False
        for cls, run, spacing, inset in (
            ("barrier", (3, 10), 2.6, -0.3),
            ("traffic_cone", (3, 8), 2.5, 0.5),
        ):
            roads = [r for r in self.roads if cls == "barrier" or r.parking == 0] or self.roads
            have = sum(m == M[cls] for m in self.box_mat)
            target = round(per_car(cls) * cars)
            for _ in range(50 * max(1, target)):  # tries: a crowded town may stay short
                if have >= target:
                    break
                have += self._edge_run(roads, cls, int(self.u(*run)), spacing, inset)
        return agents.subset(keep)

    def _edge_run(self, roads: list[Road], cls: str, n: int, spacing: float, inset: float) -> int:
        """A run of up to ``n`` objects of ``cls`` along an edge of one of ``roads``,
        ``inset`` m inside the road edge (negative: on the sidewalk), on free ground away
        from junctions; returns how many were placed."""
        road = roads[self.choice(list(range(len(roads))))]
        s0 = self.u(5, max(6.0, road.length - 5 - n * spacing))
        side = 1.0 if self.chance(0.5) else -1.0
        lat = side * (road.half_width - inset)
        ln, w, h = self._size(cls)
        placed = 0
        for i in range(n):
            p, hd = road.at(torch.tensor(s0 + i * spacing), torch.tensor(lat))
            pts = self._footprint_points(float(p[0]), float(p[1]), float(hd), ln, w)
            if self.town.material_at(p) == M["crossing"] or self._near_junction(p):
                continue
            if not self._free(pts, -inset - w / 2 - 0.05):  # off the road or on it
                continue
            self._add_box(cls, float(p[0]), float(p[1]), float(hd), ln, w, h)
            self._occupy(float(p[0]), float(p[1]), float(hd), ln, w)
            placed += 1
        return placed

    def _near_junction(self, p: torch.Tensor) -> bool:
        """Whether point p (2,) lies where two road surfaces overlap."""
        return bool(self.on_roads.flatten()[self.town._index(p)] > 1)

    def _roadworks(self) -> None:
        for _ in range(self.choice([0, 1, 2], [0.3, 0.45, 0.25])):
            k = self.choice(list(range(len(self.roads))))
            road = self.roads[k]
            s = self.u(15, max(16.0, road.length - 30))
            side = 1.0 if self.chance(0.5) else -1.0
            lat = side * (road.half_width - 0.6)
            for i in range(int(self.u(4, 9))):
                p, _ = road.at(torch.tensor(s + i * 2.5), torch.tensor(lat))
                ln, w, h = self._size("traffic_cone")
                self._add_box("traffic_cone", float(p[0]), float(p[1]), 0.0, ln, w, h)
            if self.chance(0.8):
                ln, w, h = self._size("construction_vehicle")
                p, hd = road.at(
                    torch.tensor(s + 8.0), torch.tensor(side * (road.half_width - w / 2 - 0.9))
                )
                self._add_box("construction_vehicle", float(p[0]), float(p[1]), float(hd), ln, w, h)
            for i in range(int(self.u(2, 5))):
                p, hd = road.at(
                    torch.tensor(s + i * 2.6), torch.tensor(side * (road.half_width + 0.3))
                )
                ln, w, h = self._size("barrier")
                self._add_box("barrier", float(p[0]), float(p[1]), float(hd), ln, w, h)

    # ---------------------------------------------------------------- moving agents
    def _agents(self) -> Agents:
        rows = []
        dens_v = self.cfg.objects.traffic_density
        dens_p = self.cfg.objects.pedestrian_density
        v2 = self.cfg.objects.mix == "v2"
        moving = (MOVING, self._mix(MOVING, MOVING_V2)) if v2 else self._moving_nuscenes()
        for k, road in enumerate(self.roads):
            for direction in (1.0, -1.0):
                for lane in range(road.lanes):
                    speed = direction * self.u(4.0, 12.0)
                    lat = road.lane_lateral(lane, direction)
                    s = self.u(0, 25)
                    while s < road.length:
                        cls = self.choice(*moving)
                        towing = cls == "trailer"  # nuscenes mix: a truck towing a trailer
                        cls = "truck" if towing else cls
                        ln, w, h = self._size(cls)
                        v = speed if cls != "bicycle" else direction * min(abs(speed), 5.0)
                        rows.append((k, s, lat, v, (ln, w, h), cls))
                        if towing or (v2 and cls == "truck" and self.chance(0.4)):
                            lt, wt, ht = self._size("trailer")
                            rows.append(
                                (
                                    k,
                                    s - direction * (ln / 2 + lt / 2 + 0.6),
                                    lat,
                                    v,
                                    (lt, wt, ht),
                                    "trailer",
                                )
                            )
                            s += lt
                        s += ln + self.u(12, 70) / dens_v
            for side in (-1.0, 1.0):
                s = self.u(0, 10)
                while s < road.length:
                    lat = side * (road.half_width + self.u(0.4, road.sidewalk - 0.3))
                    v = self.choice([0.0, self.u(1.0, 1.7), -self.u(1.0, 1.7)], [0.3, 0.35, 0.35])
                    rows.append((k, s, lat, v, self._size("pedestrian"), "pedestrian"))
                    s += self.u(4, 40) / dens_p
        for a, b, s in self.intersections:  # people waiting on or walking over crossings
            for _ in range(int(self.u(0, 4))):
                road = self.roads[a]
                lat = self.u(-road.half_width, road.half_width)
                gap = self.roads[b].half_width + self.roads[b].sidewalk + 2.0
                rows.append(
                    (
                        a,
                        s + gap * (1 if self.chance(0.5) else -1),
                        lat,
                        0.0,
                        self._size("pedestrian"),
                        "pedestrian",
                    )
                )
        if not rows:
            z = torch.zeros(0)
            return Agents(z.long(), z, z, z, torch.zeros(0, 3), z.long(), z.long())
        road, s0, lat, v, size, cls = zip(*rows)
        return Agents(
            road=torch.tensor(road),
            s0=torch.tensor(s0, dtype=torch.float32),
            lateral=torch.tensor(lat, dtype=torch.float32),
            speed=torch.tensor(v, dtype=torch.float32),
            size=torch.tensor(size, dtype=torch.float32),
            material=torch.tensor([M[c] for c in cls]),
            instance=torch.arange(1, len(rows) + 1),
        )
