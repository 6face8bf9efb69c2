"""The occupancy-grid observation of the same scene, for the paper's representation ablation
(a discrete grid after Isele et al. 2018 in place of the vectorised polylines).

The grid is ego-centric like the vectors: cell (i, j) has its centre at ego-frame
x = -grid_behind_m + (j + 0.5) * grid_cell_m (ahead positive) and
y = -H * grid_cell_m / 2 + (i + 0.5) * grid_cell_m (left positive), so rows run along +y and
columns along +x. Channels [C = 4], each 0 outside what it marks:

0. visible region: 1 where the cell centre is in the visible region (all 0 when
   `use_visible_region` is False);
1. drivable area: 1 on lanes and junctions;
2. observed agents: 1 under the footprint of every observed agent at its last observed pose
   (and always in the cell holding its centre, so that no agent falls between cell centres);
3. observed agents' speed: their last observed speed / speed_scale_mps in the same cells.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import shapely
from shapely.geometry import Polygon

from padai.perception.vectors import ObservationConfig
from padai.types import EgoState, Observation

GRID_CHANNELS = 4  # C


def cell_centres(cfg: ObservationConfig) -> tuple[np.ndarray, np.ndarray]:
    """Ego-frame cell centres x [H, W], y [H, W] [m]."""
    n, size = cfg.grid_cells, cfg.grid_cell_m
    xs = -cfg.grid_behind_m + (np.arange(n) + 0.5) * size
    ys = -0.5 * n * size + (np.arange(n) + 0.5) * size
    x, y = np.meshgrid(xs, ys)  # [H, W]: row i is y, column j is x
    return x, y


def cell_of(cfg: ObservationConfig, x_m: float, y_m: float) -> tuple[int, int] | None:
    """(row, column) of the cell holding an ego-frame point [m], or None outside the grid."""
    n, size = cfg.grid_cells, cfg.grid_cell_m
    j = math.floor((x_m + cfg.grid_behind_m) / size)
    i = math.floor((y_m + 0.5 * n * size) / size)
    return (i, j) if 0 <= i < n and 0 <= j < n else None


def grid_observation(obs: Observation, ego_history: Sequence[EgoState] = (),
                     cfg: ObservationConfig = ObservationConfig()) -> np.ndarray:
    """The occupancy grid [C, H, W] float32 of `obs` (layout in the module docstring).

    ego_history is accepted for the same signature as the vectors; the grid does not use it
    (the ego's own motion is in `ego_state`).
    """
    ego = obs.ego
    x, y = cell_centres(cfg)
    c, s = math.cos(ego.yaw_rad), math.sin(ego.yaw_rad)
    wx, wy = ego.x_m + c * x - s * y, ego.y_m + s * x + c * y  # world cell centres [H, W]
    grid = np.zeros((GRID_CHANNELS, cfg.grid_cells, cfg.grid_cells), dtype=np.float32)
    if cfg.use_visible_region:
        grid[0] = shapely.contains_xy(Polygon(obs.visible_region), wx, wy)
    grid[1] = shapely.contains_xy(obs.road.drivable, wx, wy)
    for a in obs.agents:
        ca, sa = math.cos(a.yaw_rad), math.sin(a.yaw_rad)
        dx, dy = wx - a.x_m, wy - a.y_m
        inside = ((np.abs(ca * dx + sa * dy) <= 0.5 * a.length_m)
                  & (np.abs(-sa * dx + ca * dy) <= 0.5 * a.width_m))
        rx, ry = a.x_m - ego.x_m, a.y_m - ego.y_m
        cell = cell_of(cfg, c * rx + s * ry, -s * rx + c * ry)
        if cell is not None:
            inside[cell] = True
        grid[2][inside] = 1.0
        grid[3][inside] = np.maximum(grid[3][inside], a.v_mps / cfg.speed_scale_mps)
    return grid
