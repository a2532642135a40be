"""The ego vehicle: a drive along a town road and its true body pose per frame.

Body frame = BEV frame (x forward, y left, z up, origin on the ground below the vehicle
reference point). ``T_world_body`` follows the road surface (pitch from the height
difference between the axles, roll from the wheels' height difference, which includes
road camber) plus body dynamics (pitch with acceleration, small bumps) when
``ego.body_motion`` is on. The camera's true pose is ``T_world_body @ T_bev_cam``; the
nominal ``T_bev_cam`` of the rig is what models and IPM are given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from bevlab.geometry.pose import from_euler, make_pose
from bevlab.world.town import Town

WHEELBASE = 2.8  # m
TRACK = 1.6  # m


@dataclass(frozen=True)
class Drive:
    """One ego drive: road index, start arc length (m), direction (+1/-1 along the arc),
    mean speed (m/s), speed wobble (amplitude m, angular frequency rad/s, phase)."""

    road: int
    s0: float
    direction: float
    speed: float
    wobble: float
    omega: float
    phase: float
    bump_phase: tuple[float, float, float, float]

    @classmethod
    def sample(cls, town: Town, duration: float, g: torch.Generator) -> Drive:
        """A random drive that stays on one road for ``duration`` seconds."""
        cfg = town.cfg.ego

        def u(a, b):
            return a + (b - a) * torch.rand((), generator=g).item()

        road = (
            int(torch.randint(len(town.roads), (), generator=g))
            if torch.rand((), generator=g) < 0.4
            else 0
        )
        speed = u(*cfg.speed)
        length = town.roads[road].length
        travel = speed * duration + cfg.speed_wobble * 2 + 40.0
        direction = 1.0 if torch.rand((), generator=g) < 0.5 else -1.0
        lo, hi = 40.0, max(41.0, length - travel - 40.0)
        s0 = u(lo, hi)
        if direction < 0:
            s0 = length - s0
        return cls(
            road,
            s0,
            direction,
            speed,
            cfg.speed_wobble,
            u(0.3, 0.9),
            u(0, 6.283),
            tuple(u(0, 6.283) for _ in range(4)),
        )

    def arc(self, t: torch.Tensor) -> torch.Tensor:
        """Arc length (m) at times t (s)."""
        return self.s0 + self.direction * (
            self.speed * t + self.wobble * torch.sin(self.omega * t + self.phase)
        )

    def accel(self, t: torch.Tensor) -> torch.Tensor:
        """Longitudinal acceleration (m/s^2) at times t."""
        return -self.wobble * self.omega**2 * torch.sin(self.omega * t + self.phase)


def lane_offset(town: Town, drive: Drive) -> float:
    """Lateral offset (m, left positive) of the ego's lane: the one next to the centre line."""
    return town.roads[drive.road].lane_lateral(0, drive.direction)


def clear_lane(town: Town, drive: Drive, times: torch.Tensor, gap: float = 8.0) -> torch.Tensor:
    """Mask (Na,) of the town's agents to keep so that none drives through the ego.

    Dropped: agents in the ego's lane closer than ``gap`` metres (plus half lengths) along
    the road at any of ``times``, and agents on any road (cross traffic at junctions)
    that come within their half length + 3 m of the ego. Traffic ahead at a distance stays.
    """
    a = town.agents
    speed = a.speed if town.cfg.objects.moving else torch.zeros_like(a.speed)
    same_lane = (a.road == drive.road) & ((a.lateral - lane_offset(town, drive)).abs() < 1.0)
    s_agent = a.s0[:, None] + speed[:, None] * times[None]
    s_ego = drive.arc(times)[None]
    close = ((s_agent - s_ego).abs() < gap + a.size[:, :1] / 2 + 2.5).any(1)
    road = town.roads[drive.road]
    ego_xy, _ = road.at(drive.arc(times), torch.full_like(times, lane_offset(town, drive)))
    near = torch.zeros(len(a), dtype=torch.bool)
    for r in a.road.unique().tolist():
        sel = torch.nonzero(a.road == r).flatten()
        pos, _ = town.roads[r].at(s_agent[sel], a.lateral[sel, None].expand(-1, len(times)))
        dist = (pos - ego_xy[None]).norm(dim=-1)
        near[sel] = (dist < a.size[sel, :1] / 2 + 3.0).any(1)
    return ~((same_lane & close) | near)


def body_poses(town: Town, drive: Drive, times: torch.Tensor) -> torch.Tensor:
    """True T_world_body (F, 4, 4) at times (F,) seconds."""
    road = town.roads[drive.road]
    s = drive.arc(times)
    pos, heading = road.at(s, torch.full_like(s, lane_offset(town, drive)))
    if drive.direction < 0:
        heading = heading + math.pi
    fwd = torch.stack([torch.cos(heading), torch.sin(heading)], -1)
    left = torch.stack([-fwd[:, 1], fwd[:, 0]], -1)
    h = town.ground_height
    z = h(pos)
    pitch = torch.atan((h(pos + fwd * WHEELBASE / 2) - h(pos - fwd * WHEELBASE / 2)) / WHEELBASE)
    roll = torch.atan((h(pos + left * TRACK / 2) - h(pos - left * TRACK / 2)) / TRACK)
    cfg = town.cfg.ego
    if cfg.body_motion:
        b = drive.bump_phase
        bump = math.radians(cfg.bump_deg)
        pitch = pitch + math.radians(cfg.pitch_per_accel_deg) * drive.accel(times)
        pitch = pitch + bump * (
            torch.sin(1.7 * times + b[0]) + torch.sin(4.1 * times + b[1])
        ) / math.sqrt(2)
        roll = roll + bump * (
            torch.sin(1.3 * times + b[2]) + torch.sin(3.7 * times + b[3])
        ) / math.sqrt(2)
    # pitch > 0 is nose up: a rotation by -pitch about the body's y (left) axis
    R = from_euler(roll, -pitch, heading)
    return make_pose(R, torch.cat([pos, z[:, None]], dim=1))
