"""The learned predictor's inputs, built from what the ego observed (one function for its
training data, `padai.learning.prediction_data`, and for inference, `padai.prediction.learned`).

Frames. Inputs are in the sample's agent frame: origin at the agent's position at its last
observed row, +x along its heading, +y to its left; `origin` holds that pose in the world
frame, so that world = origin + R(yaw) local (`from_agent_frame`). Yaws are relative to the
origin's yaw, wrapped to [-pi, pi); times are relative to the sample time [s] (<= 0). The
arrays and their shapes (H, A, R, T, K) are those of `padai.learning.prediction_data`'s module
docstring, with the layout in `PredictionDataConfig`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from padai.perception.vectors import lane_key_points
from padai.types import EgoState, ObservedAgent
from padai.world.geometry import wrap_angle
from padai.world.road import RoadMap

HISTORY_FIELDS = ('t_rel_s', 'x_m', 'y_m', 'v_mps', 'yaw_rel_rad')


@dataclass(frozen=True)
class PredictionDataConfig:
    """Layout of one sample (the letters of the module docstring)."""

    history_rows: int = 30
    """H: history rows kept; the simulator keeps 30 (3 s), so the whole observed history."""
    max_others: int = 4
    """A: other observed agents kept per sample (the nearest to the agent)."""
    other_history_rows: int = 11
    """R: history rows kept of each other agent (1 s)."""
    future_steps: int = 20
    """T: future positions, one per simulation step (0.1 s): 2 s."""
    min_history: int = 1
    """k: an agent needs at least this many history rows to become a sample."""
    step_stride: int = 1
    """Samples are taken at every step_stride-th step of an episode."""
    lane_spacing_m: float = 2.0
    """Spacing of the lane points [m]."""
    lane_chunk_vectors: int = 10
    """Vectors per lane chunk (K - 1)."""

    def __post_init__(self):
        for name in ('history_rows', 'other_history_rows', 'future_steps', 'min_history',
                     'step_stride', 'lane_chunk_vectors'):
            if getattr(self, name) < 1:
                raise ValueError(f'{name}: expected at least 1, got {getattr(self, name)}')
        if self.max_others < 0:
            raise ValueError(f'max_others: expected at least 0, got {self.max_others}')


# -- frames ----------------------------------------------------------------------------------
def to_agent_frame(xy: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """World points [..., 2] [m] into the frame of `origin` [..., 3] (x_m, y_m, yaw_rad; its
    leading dimensions broadcast against xy's) -> [..., 2] [m]."""
    c, s = np.cos(origin[..., 2]), np.sin(origin[..., 2])
    dx, dy = xy[..., 0] - origin[..., 0], xy[..., 1] - origin[..., 1]
    return np.stack([c * dx + s * dy, -s * dx + c * dy], axis=-1)


def from_agent_frame(xy: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """Agent-frame points [..., 2] [m] back into the world frame [..., 2] [m]."""
    c, s = np.cos(origin[..., 2]), np.sin(origin[..., 2])
    x, y = xy[..., 0], xy[..., 1]
    return np.stack([origin[..., 0] + c * x - s * y, origin[..., 1] + s * x + c * y], axis=-1)


def rows_to_agent_frame(rows: np.ndarray, origin: np.ndarray, t_ref_s: float) -> np.ndarray:
    """History rows [M, 5] (t_s, x_m, y_m, v_mps, yaw_rad, world) -> [M, 5] (t_rel_s, x_m, y_m,
    v_mps, yaw_rel_rad) in the frame of origin [3]."""
    out = np.empty((len(rows), 5))
    out[:, 0] = rows[:, 0] - t_ref_s
    out[:, 1:3] = to_agent_frame(rows[:, 1:3], origin)
    out[:, 3] = rows[:, 3]
    out[:, 4] = wrap_angle(rows[:, 4] - origin[2])
    return out


def rows_to_world(rows: np.ndarray, origin: np.ndarray, t_ref_s: float) -> np.ndarray:
    """The inverse of `rows_to_agent_frame` (yaws come back wrapped to [-pi, pi))."""
    out = np.empty((len(rows), 5))
    out[:, 0] = rows[:, 0] + t_ref_s
    out[:, 1:3] = from_agent_frame(rows[:, 1:3], origin)
    out[:, 3] = rows[:, 3]
    out[:, 4] = wrap_angle(rows[:, 4] + origin[2])
    return out


# -- map -------------------------------------------------------------------------------------
def lane_chunks(road: RoadMap, cfg: PredictionDataConfig) -> tuple[np.ndarray, np.ndarray]:
    """The road's lane centrelines as world-frame chunks: points [C, K, 2] [m], mask [C, K];
    consecutive chunks of a lane share their end point."""
    k = cfg.lane_chunk_vectors
    chunks = []
    for pts in lane_key_points(road, cfg.lane_spacing_m, edges=False):
        chunks += [pts[i:i + k + 1] for i in range(0, len(pts) - 1, k)]
    points = np.zeros((len(chunks), k + 1, 2), dtype=np.float32)
    mask = np.zeros((len(chunks), k + 1), dtype=np.bool_)
    for i, c in enumerate(chunks):
        points[i, :len(c)], mask[i, :len(c)] = c, True
    return points, mask


# -- samples ---------------------------------------------------------------------------------
def _right_aligned(rows: np.ndarray, n_rows: int) -> tuple[np.ndarray, np.ndarray]:
    """The last n_rows of rows [M, 5] right-aligned in [n_rows, 5], with the row mask."""
    rows = rows[-n_rows:]
    out = np.zeros((n_rows, 5), dtype=np.float32)
    mask = np.zeros(n_rows, dtype=np.bool_)
    if len(rows):
        out[n_rows - len(rows):], mask[n_rows - len(rows):] = rows, True
    return out, mask


def agent_origin(agent: ObservedAgent) -> tuple[np.ndarray, float]:
    """The agent frame [3] (x_m, y_m, yaw_rad) and time [s] of the agent's last observed row."""
    last = agent.history[-1]
    return np.array([last[1], last[2], last[4]], dtype=np.float64), float(last[0])


def agent_inputs(focal: Sequence[ObservedAgent], agents: Sequence[ObservedAgent],
                 ego: EgoState | None, cfg: PredictionDataConfig) -> dict[str, np.ndarray]:
    """The input arrays (module docstring, first dimension n = len(focal)) of each focal
    agent, in its own frame at its last observed row; `agents` are all agents of the
    observation (the focal ones among them); without `ego` its state is all zeros."""
    n, a, r = len(focal), cfg.max_others, cfg.other_history_rows
    out = {'history': np.zeros((n, cfg.history_rows, 5), np.float32),
           'history_mask': np.zeros((n, cfg.history_rows), np.bool_),
           'others': np.zeros((n, a, r, 5), np.float32),
           'others_mask': np.zeros((n, a, r), np.bool_),
           'ego': np.zeros((n, 4), np.float32),
           'agent_size': np.zeros((n, 3), np.float32),
           'origin': np.zeros((n, 3), np.float64)}
    positions = np.array([[o.x_m, o.y_m] for o in agents]).reshape(-1, 2)
    for i, ag in enumerate(focal):
        origin, t_ref = agent_origin(ag)
        out['origin'][i] = origin
        local = rows_to_agent_frame(np.asarray(ag.history, np.float64), origin, t_ref)
        out['history'][i], out['history_mask'][i] = _right_aligned(local, cfg.history_rows)
        out['agent_size'][i] = (ag.length_m, ag.width_m, float(ag.agent_class == 'truck'))
        if ego is not None:
            xy = to_agent_frame(np.array([ego.x_m, ego.y_m]), origin)
            out['ego'][i] = (xy[0], xy[1], ego.v_mps, wrap_angle(ego.yaw_rad - origin[2]))
        dist = np.hypot(positions[:, 0] - origin[0], positions[:, 1] - origin[1])
        near = [j for j in np.argsort(dist, kind='stable')
                if agents[j].agent_id != ag.agent_id][:a]
        for slot, j in enumerate(near):
            rows = rows_to_agent_frame(np.asarray(agents[j].history, np.float64), origin, t_ref)
            out['others'][i, slot], out['others_mask'][i, slot] = _right_aligned(rows, r)
    return out
