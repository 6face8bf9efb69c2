"""The policy's observation of the perceived world, in the representation its config names:
the paper's polylines (`padai.perception.vectors`, layout in its module docstring) or the
occupancy grid of the representation ablation (`padai.perception.grid`). One entry point, so
that the environment, the deployed planner and the checkpoint's shapes never disagree.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from padai.perception.grid import GRID_CHANNELS, grid_observation
from padai.perception.vectors import (EGO_FEATURES, ego_state_features, ObservationConfig,
                                      VECTOR_FEATURES, vector_observation)
from padai.types import EgoState, Observation


def observation_shapes(cfg: ObservationConfig) -> dict[str, tuple[tuple[int, ...], type]]:
    """Name -> (shape, dtype) of every array `observe` returns."""
    ego = ((EGO_FEATURES,), np.float32)
    if cfg.representation == 'grid':
        return {'grid': ((GRID_CHANNELS, cfg.grid_cells, cfg.grid_cells), np.float32),
                'ego_state': ego}
    p, v = cfg.max_polylines, cfg.max_vectors
    return {'vectors': ((p, v, VECTOR_FEATURES), np.float32), 'vector_mask': ((p, v), np.bool_),
            'polyline_type': ((p,), np.int64), 'polyline_mask': ((p,), np.bool_),
            'ego_state': ego}


def observe(obs: Observation, ego_history: Sequence[EgoState],
            cfg: ObservationConfig = ObservationConfig()) -> dict[str, np.ndarray]:
    """The observation of `obs` in `cfg.representation` (vector or grid)."""
    if cfg.representation == 'grid':
        return {'grid': grid_observation(obs, ego_history, cfg),
                'ego_state': ego_state_features(obs, cfg)}
    return vector_observation(obs, ego_history, cfg)
