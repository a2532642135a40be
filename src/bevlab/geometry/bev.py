"""The BEV grid: extent, resolution, cell centres and index conventions.

Conventions (PON, see DESIGN.md):
    * BEV frame: gravity-aligned vehicle frame, x forward, y left, z up (metres);
    * arrays are ``[..., Hb, Wb]``; row 0 is the *nearest* row (x = near), column 0 the
      *leftmost* column (largest y); cell values describe cell centres;
    * normalised coordinates are those of ``torch.nn.functional.grid_sample`` with
      ``align_corners=False``: -1 and +1 are the outer *edges* of the grid, so the centre
      of cell (i, j) is at ((2j + 1) / Wb - 1, (2i + 1) / Hb - 1). bevlab always samples
      BEV tensors with ``align_corners=False``.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class BEVGrid:
    """A metric BEV grid.

    Args:
        x: (near, far) forward extent in metres, near < far.
        y: (left, right) lateral extent as BEV y-coordinates, left > right
            (e.g. (16, -16): 16 m to the left and 16 m to the right).
        resolution: cell size in metres.
        z: (low, high) height band in metres used by lifting models (voxel heights).
    """

    x: tuple[float, float]
    y: tuple[float, float]
    resolution: float
    z: tuple[float, float] = (-1.0, 3.0)

    def __post_init__(self) -> None:
        for name in ("x", "y", "z"):  # accept lists from configs
            object.__setattr__(self, name, tuple(float(v) for v in getattr(self, name)))
        object.__setattr__(self, "resolution", float(self.resolution))
        near, far = self.x
        left, right = self.y
        if self.resolution <= 0:
            raise ValueError(f"BEVGrid.resolution must be > 0 metres, got {self.resolution}")
        if not far > near:
            raise ValueError(f"BEVGrid.x must be (near, far) with far > near, got {self.x}")
        if not left > right:
            raise ValueError(
                f"BEVGrid.y must be (left, right) in BEV y (left positive) with left > right, got {self.y}"
            )
        if not self.z[1] > self.z[0]:
            raise ValueError(f"BEVGrid.z must be (low, high) with high > low, got {self.z}")
        for name, span in (("x", far - near), ("y", left - right)):
            n = span / self.resolution
            if abs(n - round(n)) > 1e-6:
                raise ValueError(
                    f"BEVGrid.{name} span {span} m is not a whole number of {self.resolution} m cells"
                )

    @property
    def shape(self) -> tuple[int, int]:
        """(Hb, Wb): rows along x (forward), columns along y (left to right)."""
        return (
            round((self.x[1] - self.x[0]) / self.resolution),
            round((self.y[0] - self.y[1]) / self.resolution),
        )

    def cell_centres(self, device=None, dtype=torch.float32) -> torch.Tensor:
        """Metric (x, y) of every cell centre, (Hb, Wb, 2)."""
        Hb, Wb = self.shape
        i = torch.arange(Hb, device=device, dtype=dtype)
        j = torch.arange(Wb, device=device, dtype=dtype)
        x = self.x[0] + (i + 0.5) * self.resolution
        y = self.y[0] - (j + 0.5) * self.resolution
        xx, yy = torch.meshgrid(x, y, indexing="ij")
        return torch.stack([xx, yy], dim=-1)

    def cells_in(self, labels: BEVGrid) -> tuple[torch.Tensor, torch.Tensor]:
        """Where this grid's cells lie in the arrays of a label grid ``labels`` of the same
        axes: row indices (Hb,) and column indices (Wb,) into ``labels``' (rows, columns),
        each the label cell holding this cell's centre (nearest-cell resampling). This grid
        must be a window of whole label cells, its resolution a whole multiple of the
        labels' (k label cells a cell: the one at k // 2 is taken); ValueError otherwise."""
        r = labels.resolution
        k, r0, c0 = (
            self.resolution / r,
            (self.x[0] - labels.x[0]) / r,
            (labels.y[0] - self.y[0]) / r,
        )
        if any(abs(v - round(v)) > 1e-6 for v in (k, r0, c0)):
            raise ValueError(
                f"grid (x {list(self.x)}, y {list(self.y)}, {self.resolution} m) is not on whole "
                f"cells of the label grid (x {list(labels.x)}, y {list(labels.y)}, {r} m)"
            )
        k, r0, c0 = round(k), round(r0), round(c0)
        (Hb, Wb), (Hl, Wl) = self.shape, labels.shape
        if r0 < 0 or c0 < 0 or r0 + k * Hb > Hl or c0 + k * Wb > Wl:
            raise ValueError(
                f"grid (x {list(self.x)}, y {list(self.y)}) is not inside the label grid "
                f"(x {list(labels.x)}, y {list(labels.y)})"
            )
        return r0 + k * torch.arange(Hb) + k // 2, c0 + k * torch.arange(Wb) + k // 2

    def metric_to_index(self, xy: torch.Tensor) -> torch.Tensor:
        """Continuous (row, col) (..., 2) of metric (x, y) (..., 2); cell (i, j) centre -> (i, j)."""
        row = (xy[..., 0] - self.x[0]) / self.resolution - 0.5
        col = (self.y[0] - xy[..., 1]) / self.resolution - 0.5
        return torch.stack([row, col], dim=-1)

    def index_to_metric(self, rc: torch.Tensor) -> torch.Tensor:
        """Metric (x, y) (..., 2) of continuous (row, col) (..., 2)."""
        x = self.x[0] + (rc[..., 0] + 0.5) * self.resolution
        y = self.y[0] - (rc[..., 1] + 0.5) * self.resolution
        return torch.stack([x, y], dim=-1)

    def metric_to_cell(self, xy: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Integer (row, col) (..., 2) of the cell containing (x, y), and an inside mask (...,)."""
        rc = torch.floor(self.metric_to_index(xy) + 0.5).long()
        Hb, Wb = self.shape
        inside = (rc[..., 0] >= 0) & (rc[..., 0] < Hb) & (rc[..., 1] >= 0) & (rc[..., 1] < Wb)
        return rc, inside

    def metric_to_normalized(self, xy: torch.Tensor) -> torch.Tensor:
        """``grid_sample`` coordinates (..., 2) = (u, v) of metric (x, y), align_corners=False.

        u indexes columns (lateral, -1 at the left edge), v rows (-1 at the near edge).
        """
        near, far = self.x
        left, right = self.y
        u = 2.0 * (left - xy[..., 1]) / (left - right) - 1.0
        v = 2.0 * (xy[..., 0] - near) / (far - near) - 1.0
        return torch.stack([u, v], dim=-1)

    def contains(self, xy: torch.Tensor) -> torch.Tensor:
        """Boolean (...,): metric (x, y) lies inside the grid's extent."""
        return (
            (xy[..., 0] >= self.x[0])
            & (xy[..., 0] < self.x[1])
            & (xy[..., 1] <= self.y[0])
            & (xy[..., 1] > self.y[1])
        )


def points_to_bev(points_cam: torch.Tensor, T_bev_cam: torch.Tensor) -> torch.Tensor:
    """BEV-frame points (..., N, 3) of camera-frame points (..., N, 3) via T_bev_cam (..., 4, 4).

    The BEV projection (thesis Eq. 3.6) keeps ``[..., :2]`` (x, y) and drops z (up).
    """
    R, t = T_bev_cam[..., :3, :3], T_bev_cam[..., :3, 3]
    return points_cam @ R.transpose(-1, -2) + t[..., None, :]
