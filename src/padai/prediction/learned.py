"""The learned short-term predictor (paper Sec. III.C-D): the policy's VectorNet encoder on an
agent-centric vectorised scene, and a head regressing the agent's next 2 s.

Inputs (the arrays of `padai.prediction.features`, agent frame) become polylines in the layout
of the ego's observation (`padai.perception.vectors`), F = 9 features a vector: (x_start, y_start,
x_end, y_end, speed, cos_yaw, sin_yaw, t_rel_s, valid), positions divided by `position_scale_m`,
speeds by `speed_scale_mps`, yaws relative to the agent's heading. Polylines, padding last: the
agent's own history (type `ego_history`, the slot of the frame's owner), the ego vehicle's state
(type `agent`, one zero-length vector), the other observed agents' histories (`agent`), and the
`max_lanes` lane chunks nearest the agent within `lane_radius_m` (`lane`). The encoder's state
token is the agent's kinematics (`state_features`). The head predicts offsets from constant
velocity: the output is the constant-velocity future plus the head's [T, 2] correction [m].

Context (the ego and the lanes) comes from the `Observation`; a caller that passes only the
agents (the bare `Predictor` protocol) gets a prediction from the agents' histories alone, a
case the model is trained for by dropping the context of a share of the training samples.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

from padai.model import POLYLINE_TYPES, VectorNetEncoder
from padai.model.layers import MLP
from padai.prediction.features import (agent_inputs, from_agent_frame, lane_chunks,
                                       PredictionDataConfig)
from padai.prediction.predictor import Prediction
from padai.types import Observation, ObservedAgent

CHECKPOINT_KIND = 'padai_learned_predictor'
CHECKPOINT_FORMAT = 1
STATE_FEATURES = 7  # E: speed, acceleration, yaw rate, length, width, is_truck, history span
_OWN, _AGENT, _LANE = (POLYLINE_TYPES.index(n) for n in ('ego_history', 'agent', 'lane'))


@dataclass(frozen=True)
class FeatureScales:
    """Normalisation of the input features (fixed scales, stored with the weights)."""

    position_scale_m: float = 50.0
    """Agent-frame positions are divided by this [m]."""
    speed_scale_mps: float = 15.0
    """Speeds are divided by this [m/s]."""
    accel_scale_mps2: float = 4.0
    """The state token's acceleration is divided by this [m/s^2]."""
    length_scale_m: float = 10.0
    """The state token's length and width are divided by this [m]."""


@dataclass(frozen=True)
class PredictorModelConfig:
    """Inputs used and size of the network."""

    history_vectors: int = 10
    """Vectors of the agent's own history (at 0.1 s: 1 s), at most H - 1."""
    other_vectors: int = 10
    """Vectors of each other agent's history, at most R - 1."""
    max_lanes: int = 16
    """Lane chunks kept per sample, the nearest first."""
    lane_radius_m: float = 60.0
    """Lane chunks farther than this from the agent are left out [m]."""
    width: int = 64
    """Encoder width (subgraph output, attention, state embedding)."""
    heads: int = 4
    """Attention heads of the global graph."""
    subgraph_layers: int = 3
    """Layers of the polyline subgraph."""
    global_layers: int = 1
    """Self-attention layers of the global graph."""
    head_hidden: int = 128
    """Width of the head's two hidden layers."""
    future_steps: int = 20
    """T: predicted positions, 0.1 s apart."""
    dt_s: float = 0.1
    """Spacing of the predicted positions [s]."""
    scales: FeatureScales = field(default_factory=FeatureScales)
    """Feature normalisation."""


# -- features --------------------------------------------------------------------------------
def _track_vectors(rows: torch.Tensor, mask: torch.Tensor, sc: FeatureScales
                   ) -> tuple[torch.Tensor, torch.Tensor]:
    """Right-aligned history rows [..., R, 5] (t_rel, x, y, v, yaw_rel) with mask [..., R] ->
    vectors [..., R - 1, F] joining consecutive real rows (one zero-length vector for a single
    row) and their mask [..., R - 1]."""
    r = rows.shape[-2]
    n = mask.sum(-1)  # [...]
    first = (r - n).clamp(max=r - 1)
    first_row = torch.gather(rows, -2, first[..., None, None].expand(*first.shape, 1, 5))
    filled = torch.where(mask[..., None], rows, first_row)  # [..., R, 5]
    start, end = filled[..., :-1, :], filled[..., 1:, :]
    vmask = mask[..., 1:] & (mask[..., :-1] | (n == 1)[..., None])
    ps = sc.position_scale_m
    feat = torch.stack([start[..., 1] / ps, start[..., 2] / ps, end[..., 1] / ps,
                        end[..., 2] / ps, end[..., 3] / sc.speed_scale_mps,
                        torch.cos(end[..., 4]), torch.sin(end[..., 4]), end[..., 0],
                        torch.ones_like(end[..., 0])], dim=-1)  # [..., R - 1, F]
    return feat * vmask[..., None], vmask


def _lane_vectors(points: torch.Tensor, mask: torch.Tensor, sc: FeatureScales
                  ) -> tuple[torch.Tensor, torch.Tensor]:
    """Agent-frame lane chunks [..., K, 2] [m] with mask [..., K] -> static vectors
    [..., K - 1, F] and their mask."""
    start, end = points[..., :-1, :], points[..., 1:, :]
    d = end - start
    norm = torch.linalg.vector_norm(d, dim=-1).clamp(min=1e-9)
    vmask = mask[..., :-1] & mask[..., 1:]
    zero = torch.zeros_like(norm)
    ps = sc.position_scale_m
    feat = torch.stack([start[..., 0] / ps, start[..., 1] / ps, end[..., 0] / ps,
                        end[..., 1] / ps, zero, d[..., 0] / norm, d[..., 1] / norm, zero,
                        torch.ones_like(norm)], dim=-1)  # [..., K - 1, F]
    return feat * vmask[..., None], vmask


def _nearest_lanes(points: torch.Tensor, mask: torch.Tensor, origin: torch.Tensor,
                   cfg: PredictorModelConfig) -> tuple[torch.Tensor, torch.Tensor]:
    """World lane chunks [B, C, K, 2] (mask [B, C, K]) -> the max_lanes nearest to each origin
    [B, 3] within lane_radius_m, in its agent frame: [B, L, K, 2], mask [B, L, K]."""
    c, s = torch.cos(origin[:, 2]), torch.sin(origin[:, 2])  # [B]
    dx = points[..., 0] - origin[:, None, None, 0]
    dy = points[..., 1] - origin[:, None, None, 1]
    local = torch.stack([c[:, None, None] * dx + s[:, None, None] * dy,
                         -s[:, None, None] * dx + c[:, None, None] * dy], dim=-1)
    dist = torch.linalg.vector_norm(local, dim=-1).masked_fill(~mask, math.inf)  # [B, C, K]
    near = dist.amin(-1)  # [B, C]
    k = min(cfg.max_lanes, near.shape[1])
    # A stable sort, so that ties (chunks sharing an end point) resolve the same everywhere.
    order = torch.sort(near, dim=1, stable=True).indices[:, :k]  # [B, L]
    keep = torch.gather(near, 1, order) <= cfg.lane_radius_m  # [B, L]
    kk = points.shape[2]
    local = torch.gather(local, 1, order[..., None, None].expand(-1, -1, kk, 2))
    lane_mask = torch.gather(mask, 1, order[..., None].expand(-1, -1, kk)) & keep[..., None]
    return local.float(), lane_mask


def state_features(history: torch.Tensor, history_mask: torch.Tensor,
                   agent_size: torch.Tensor, sc: FeatureScales) -> torch.Tensor:
    """The agent's kinematics [B, E]: speed, acceleration and yaw rate from its last two rows
    (0 unless they are one step apart), length, width, is_truck, observed span / 3 s."""
    last, prev = history[:, -1], history[:, -2]
    step = last[:, 0] - prev[:, 0]
    ok = history_mask[:, -2] & ((step - 0.1).abs() < 1e-3)
    safe = torch.where(ok, step, torch.ones_like(step))
    accel = torch.where(ok, (last[:, 3] - prev[:, 3]) / safe, torch.zeros_like(step))
    yaw_rate = torch.where(ok, torch.remainder(last[:, 4] - prev[:, 4] + math.pi, 2 * math.pi)
                           - math.pi, torch.zeros_like(step)) / safe
    span = -torch.where(history_mask, history[..., 0], torch.zeros_like(history[..., 0])).amin(1)
    return torch.stack([last[:, 3] / sc.speed_scale_mps, accel / sc.accel_scale_mps2, yaw_rate,
                        agent_size[:, 0] / sc.length_scale_m, agent_size[:, 1] / sc.length_scale_m,
                        agent_size[:, 2], span / 3.0], dim=-1)


def build_features(batch: Mapping[str, torch.Tensor], lane_points: torch.Tensor,
                   lane_mask: torch.Tensor, context: torch.Tensor, cfg: PredictorModelConfig
                   ) -> dict[str, torch.Tensor]:
    """Encoder inputs from a batch of B samples (the `prediction_data` arrays as tensors, the
    world lane chunks of each sample [B, C, K, 2] with mask [B, C, K]); context [B] bool: use
    the ego and the lanes (False: leave them out).

    Returns `vectors` [B, P, V, F], `vector_mask` [B, P, V], `polyline_type` [B, P],
    `polyline_mask` [B, P], `ego_state` [B, E] (the agent's state token) and `cv` [B, T, 2],
    the constant-velocity future in the agent frame [m].
    """
    sc = cfg.scales
    hist, hmask = batch['history'][:, -(cfg.history_vectors + 1):], \
        batch['history_mask'][:, -(cfg.history_vectors + 1):]
    b = hist.shape[0]
    own, own_m = _track_vectors(hist, hmask, sc)  # [B, hv, F]
    others, others_m = _track_vectors(batch['others'][:, :, -(cfg.other_vectors + 1):],
                                      batch['others_mask'][:, :, -(cfg.other_vectors + 1):], sc)
    ego = batch['ego']  # [B, 4]: x, y, v, yaw_rel
    ego_rows = torch.stack([torch.zeros_like(ego[:, 0]), ego[:, 0], ego[:, 1], ego[:, 2],
                            ego[:, 3]], dim=-1)[:, None, None, :].expand(-1, 1, 2, 5)
    ego_mask = torch.stack([torch.zeros_like(context), context], dim=-1)[:, None]  # [B, 1, 2]
    ego_v, ego_m = _track_vectors(ego_rows, ego_mask, sc)  # [B, 1, 1, F]
    lanes, lanes_m = _nearest_lanes(lane_points, lane_mask, batch['origin'], cfg)
    lanes_m = lanes_m & context[:, None, None]
    lane_v, lane_m = _lane_vectors(lanes, lanes_m, sc)  # [B, L, K - 1, F]
    groups = [(own[:, None], own_m[:, None], _OWN), (ego_v, ego_m, _AGENT),
              (others, others_m, _AGENT), (lane_v, lane_m, _LANE)]
    v = max(g[0].shape[2] for g in groups)
    vectors, masks, types = [], [], []
    for vec, m, kind in groups:
        pad = v - vec.shape[2]
        vectors.append(nn.functional.pad(vec, (0, 0, 0, pad)))  # [B, p, V, F]
        masks.append(nn.functional.pad(m, (0, pad)))
        types.append(torch.full(m.shape[:2], kind, dtype=torch.long))
    vector_mask = torch.cat(masks, dim=1)  # [B, P, V]
    polyline_mask = vector_mask.any(-1)
    tau = cfg.dt_s * torch.arange(1, cfg.future_steps + 1, dtype=hist.dtype)  # [T]
    speed = hist[:, -1, 3]
    cv = torch.stack([speed[:, None] * tau, torch.zeros(b, len(tau))], dim=-1)  # [B, T, 2]
    return {'vectors': torch.cat(vectors, dim=1), 'vector_mask': vector_mask,
            'polyline_type': torch.cat(types, dim=1) * polyline_mask,
            'polyline_mask': polyline_mask,
            'ego_state': state_features(hist, hmask, batch['agent_size'], sc), 'cv': cv}


# -- the network -----------------------------------------------------------------------------
class TrajectoryPredictorNet(nn.Module):
    """VectorNet encoder + an MLP head: features (`build_features`) -> future positions
    [B, T, 2] in the agent frame [m]."""

    def __init__(self, cfg: PredictorModelConfig):
        super().__init__()
        self.cfg = cfg
        self.encoder = VectorNetEncoder(feature_dim=9, ego_dim=STATE_FEATURES, width=cfg.width,
                                        heads=cfg.heads, subgraph_layers=cfg.subgraph_layers,
                                        global_layers=cfg.global_layers)
        # A small output layer: the untrained model starts close to constant velocity.
        self.head = MLP(cfg.width + STATE_FEATURES, cfg.head_hidden, 2 * cfg.future_steps,
                        num_hidden=2, out_gain=0.01)

    def forward(self, feats: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """Features -> positions [B, T, 2] [m]."""
        enc = self.encoder(feats)
        delta = self.head(torch.cat([enc.state, feats['ego_state']], dim=-1))  # [B, 2T]
        return feats['cv'] + delta.reshape(-1, self.cfg.future_steps, 2)  # [B, T, 2]


def to_tensors(arrays: Mapping[str, np.ndarray], index: np.ndarray | slice = slice(None)
               ) -> dict[str, torch.Tensor]:
    """The per-sample input arrays (rows `index`) as tensors (float32; origin float64)."""
    keys = ('history', 'history_mask', 'others', 'others_mask', 'ego', 'agent_size', 'origin')
    return {k: torch.from_numpy(np.ascontiguousarray(arrays[k][index])) for k in keys}


# -- checkpoints -----------------------------------------------------------------------------
def model_config_from(d: Mapping) -> PredictorModelConfig:
    """A PredictorModelConfig from its plain-dict form."""
    d = dict(d)
    return PredictorModelConfig(**{**d, 'scales': FeatureScales(**d['scales'])})


def save_predictor(path: Path, model: TrajectoryPredictorNet, data_cfg: PredictionDataConfig,
                   seed: int, **extra) -> Path:
    """Write weights and settings as plain containers (`torch.load(weights_only=True)` reads
    them): kind, format, code_version, model (state dict), model_config and data_config
    (dicts), normalisation (the feature scales), seed, and whatever `extra` holds (plain)."""
    from padai.model.checkpoint import code_version

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cfg = asdict(model.cfg)
    ckpt = {'kind': CHECKPOINT_KIND, 'format': CHECKPOINT_FORMAT, 'code_version': code_version(),
            'model': {k: v.detach().clone() for k, v in model.state_dict().items()},
            'model_config': cfg, 'normalisation': cfg['scales'],
            'data_config': asdict(data_cfg), 'seed': int(seed), **extra}
    tmp = path.with_name(path.name + '.tmp')
    torch.save(ckpt, tmp)
    tmp.replace(path)
    return path


def load_predictor(path: Path) -> tuple[TrajectoryPredictorNet, PredictionDataConfig, dict]:
    """The network (eval mode), its data config and the raw checkpoint, read weights-only."""
    ckpt = torch.load(Path(path), map_location='cpu', weights_only=True)
    if not isinstance(ckpt, dict) or ckpt.get('kind') != CHECKPOINT_KIND \
            or ckpt.get('format') != CHECKPOINT_FORMAT:
        raise ValueError(f'{path}: not a learned-predictor checkpoint of format '
                         f'{CHECKPOINT_FORMAT}')
    model = TrajectoryPredictorNet(model_config_from(ckpt['model_config']))
    model.load_state_dict(ckpt['model'])
    return model.eval(), PredictionDataConfig(**ckpt['data_config']), ckpt


# -- the Predictor ---------------------------------------------------------------------------
_ROAD_LANES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _track_kinematics(xy: np.ndarray, v0: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Yaw [T+1] (relative to the frame) and speed [T+1] along agent-frame points [T+1, 2]
    starting at the origin with speed v0: central differences, the last one backward; the yaw
    holds while the agent (nearly) stands."""
    vel = np.gradient(xy, dt, axis=0)  # [T+1, 2]
    speed = np.hypot(vel[:, 0], vel[:, 1])
    speed[0] = v0
    yaw = np.zeros(len(xy))
    for k in range(1, len(xy)):
        yaw[k] = math.atan2(vel[k, 1], vel[k, 0]) if speed[k] > 0.2 else yaw[k - 1]
    return np.unwrap(yaw), speed


class LearnedPredictor:
    """The trained network behind the `Predictor` protocol (world frame, absolute times)."""

    name = 'learned'

    def __init__(self, model: TrajectoryPredictorNet, data_cfg: PredictionDataConfig):
        self.model = model.eval()
        self.data_cfg = data_cfg

    @classmethod
    def load(cls, path: Path) -> 'LearnedPredictor':
        """From a checkpoint written by `save_predictor` (read weights-only)."""
        model, data_cfg, _ = load_predictor(path)
        return cls(model, data_cfg)

    def _lanes(self, observation: Observation | None) -> tuple[torch.Tensor, torch.Tensor]:
        if observation is None:
            return torch.zeros(1, 2, 2), torch.zeros(1, 2, dtype=torch.bool)
        cache = _ROAD_LANES.setdefault(observation.road, {})
        if self.data_cfg not in cache:
            pts, mask = lane_chunks(observation.road, self.data_cfg)
            cache[self.data_cfg] = (torch.from_numpy(pts).double(), torch.from_numpy(mask))
        return cache[self.data_cfg]

    @torch.no_grad()
    def local_futures(self, agents: Sequence[ObservedAgent],
                      observation: Observation | None = None) -> tuple[np.ndarray, dict]:
        """One forward for all agents: positions [n, T, 2] in each one's frame at its last
        observed row, and the input arrays (their `origin` [n, 3] places the frames)."""
        raw = agent_inputs(agents, agents, observation.ego if observation else None,
                           self.data_cfg)
        batch = to_tensors(raw)
        pts, mask = self._lanes(observation)
        n = len(agents)
        context = torch.full((n,), observation is not None)
        feats = build_features(batch, pts.expand(n, *pts.shape), mask.expand(n, *mask.shape),
                               context, self.model.cfg)
        return self.model(feats).double().numpy(), raw

    def predict(self, agents: tuple[ObservedAgent, ...], now_s: float, horizon_s: float,
                dt_s: float, observation: Observation | None = None) -> list[Prediction]:
        """Predictions sampled at now_s + k dt_s, k = 0..horizon_s / dt_s. An agent last seen
        `age` seconds ago is predicted from then, so its samples start `age` into the model's
        future; past the model's 2 s each track goes on straight at its final velocity."""
        if not agents:
            return []
        local, raw = self.local_futures(agents, observation)
        cfg = self.model.cfg
        t_model = cfg.dt_s * np.arange(cfg.future_steps + 1)  # [T+1]
        tau = np.arange(0.0, horizon_s + 0.5 * dt_s, dt_s)  # [Q]
        out = []
        for i, a in enumerate(agents):
            xy = np.concatenate([np.zeros((1, 2)), local[i]])  # [T+1, 2]
            yaw, speed = _track_kinematics(xy, a.v_mps, cfg.dt_s)
            q = tau + a.time_since_seen_s
            over = np.maximum(q - t_model[-1], 0.0)
            last_vel = (xy[-1] - xy[-2]) / cfg.dt_s
            pts = np.stack([np.interp(q, t_model, xy[:, 0]) + over * last_vel[0],
                            np.interp(q, t_model, xy[:, 1]) + over * last_vel[1]], axis=-1)
            world = from_agent_frame(pts, raw['origin'][i])  # [Q, 2]
            out.append(Prediction(
                a.agent_id, now_s + tau, world[:, 0], world[:, 1],
                np.interp(q, t_model, yaw) + raw['origin'][i, 2],
                np.interp(q, t_model, speed), a.length_m, a.width_m))
        return out
