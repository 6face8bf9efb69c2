"""Auto-labelled data for the learned short-term predictor (paper Sec. III.D, "Prediction Model
Pretraining"): what the ego observed of each agent, and where the simulator says it went.

Episodes are rolled out with the registered planners driving the ego, in every mode of every
scenario, for the given seeds. At every `step_stride`-th step, every agent observed at that
step (time since seen 0) with at least `min_history` history rows becomes one sample: its
observed history exactly as `Observation.agents` holds it, the other agents of that
observation, the ego's state, and, as the target, its true future positions over the next
`future_steps` steps, read from the episode's `StepRecord`s. A hidden agent contributes nothing
while hidden, and nothing ever enters an input that the ego did not observe.

Frames. Inputs and targets are in the sample's agent frame: origin at the agent's position at
the sample time, +x along its heading, +y to its left; `origin` holds that pose in the world
frame, so that world = origin + R(yaw) local (`from_agent_frame`). Yaws are relative to the
origin's yaw, wrapped to [-pi, pi); times are relative to the sample time [s] (<= 0).

Files, one per split (`train.npz`, `heldout.npz`, numpy compressed; N samples):

    history          [N, H, 5]  float32  the agent's observed history: t_rel_s, x_m, y_m, v_mps,
                                         yaw_rel_rad; right-aligned (last row = the sample
                                         time), padding rows first and all zeros
    history_mask     [N, H]     bool     True for a real row
    others           [N, A, R, 5] float32  the nearest A other agents of the same observation
                                         (hidden ones included while they are remembered),
                                         their last R history rows, same layout
    others_mask      [N, A, R]  bool
    ego              [N, 4]     float32  the ego's state: x_m, y_m, v_mps, yaw_rel_rad
    agent_size       [N, 3]     float32  length_m, width_m, is_truck (0 or 1)
    future           [N, T, 2]  float32  true positions x_m, y_m at 0.1 s .. T * 0.1 s ahead
    future_mask      [N, T]     bool     False once the agent has left the map or the episode
                                         has ended (its position is then unknown, stored as 0)
    origin           [N, 3]     float64  the agent frame in the world: x_m, y_m, yaw_rad
    t_s              [N]        float64  sample time [s]
    agent_id         [N]        int64
    seed             [N]        int64    episode seed
    scenario         [N]        int64    index into `scenario_names`
    mode             [N]        int64    index into that scenario's modes (`dataset.json`)
    planner          [N]        int64    index into `planner_names`
    scenario_names   [S]        str
    planner_names    [Q]        str
    lane_points      [S, C, K, 2] float32  every scenario's lane centrelines in the world frame,
                                         as chunks of K points (K - 1 vectors, `lane_spacing_m`
                                         apart), shared by all samples of the scenario; the
                                         model moves the chunks near each agent into its frame
    lane_mask        [S, C, K]  bool

with H = `history_rows`, A = `max_others`, R = `other_history_rows`, T = `future_steps`. The
sidecar `dataset.json` records the collection parameters (scenarios and their modes, seeds of
each split, planners, this config, sample counts, code version, wall time).
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from padai.geometry import wrap_angle
from padai.observation import lane_key_points
from padai.road import RoadMap
from padai.sim import EgoState, EpisodeRecord, Observation, ObservedAgent

DATASET_FORMAT = 1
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


def future_targets(record: EpisodeRecord, step_index: int, agent_ids: Sequence[int],
                   origins: np.ndarray, cfg: PredictionDataConfig
                   ) -> tuple[np.ndarray, np.ndarray]:
    """True positions of the agents over the steps after `step_index`, in their frames
    (origins [n, 3]): future [n, T, 2] float32 [m], future_mask [n, T] bool."""
    n, t = len(agent_ids), cfg.future_steps
    future = np.zeros((n, t, 2), np.float64)
    mask = np.zeros((n, t), np.bool_)
    for k in range(t):
        if step_index + 1 + k >= len(record.steps):
            break
        st = record.steps[step_index + 1 + k]
        where = {int(a): j for j, a in enumerate(st.agent_ids)}
        for i, agent_id in enumerate(agent_ids):
            j = where.get(int(agent_id))
            if j is not None:
                future[i, k], mask[i, k] = st.agent_states[j, :2], True
    local = to_agent_frame(future, origins[:, None, :])
    return np.where(mask[..., None], local, 0.0).astype(np.float32), mask


def episode_samples(observations: Sequence[Observation], record: EpisodeRecord,
                    cfg: PredictionDataConfig) -> dict[str, np.ndarray]:
    """Samples from observations of one episode (any subset of its steps, e.g. the decision
    steps of an RL rollout) labelled from its record; arrays as the module docstring's, without
    the episode- and file-level ones (seed, scenario, mode, planner, names, lanes)."""
    dt = record.steps[1].t_s - record.steps[0].t_s if len(record.steps) > 1 else 0.1
    parts = []
    for obs in observations:
        index = int(round(obs.t_s / dt))
        if index % cfg.step_stride:
            continue
        focal = [a for a in obs.agents
                 if a.time_since_seen_s == 0.0 and len(a.history) >= cfg.min_history]
        if not focal:
            continue
        if abs(record.steps[index].t_s - obs.t_s) > 1e-6:
            raise ValueError(f'observation at {obs.t_s} s does not match step {index} of the '
                             f'record ({record.steps[index].t_s} s)')
        arrays = agent_inputs(focal, obs.agents, obs.ego, cfg)
        ids = [a.agent_id for a in focal]
        arrays['future'], arrays['future_mask'] = future_targets(
            record, index, ids, arrays['origin'], cfg)
        arrays['t_s'] = np.full(len(focal), obs.t_s)
        arrays['agent_id'] = np.array(ids, np.int64)
        parts.append(arrays)
    return concat_samples(parts, cfg)


def concat_samples(parts: Sequence[dict[str, np.ndarray]], cfg: PredictionDataConfig
                   ) -> dict[str, np.ndarray]:
    """Per-sample arrays of several batches joined along the first dimension (an empty
    batch of the right shapes when there is none)."""
    if parts:
        return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    empty = agent_inputs([], [], None, cfg)
    empty['future'] = np.zeros((0, cfg.future_steps, 2), np.float32)
    empty['future_mask'] = np.zeros((0, cfg.future_steps), np.bool_)
    empty['t_s'], empty['agent_id'] = np.zeros(0), np.zeros(0, np.int64)
    return empty


# -- collection ------------------------------------------------------------------------------
class RecordingPlanner:
    """A planner wrapper that keeps every observation it is asked to plan on."""

    def __init__(self, planner):
        self.planner, self.name = planner, planner.name
        self.observations: list[Observation] = []

    def reset(self, scenario) -> None:
        self.observations = []
        self.planner.reset(scenario)

    def plan(self, observation: Observation):
        self.observations.append(observation)
        return self.planner.plan(observation)


@dataclass(frozen=True)
class CollectionConfig:
    """What to roll out: every planner in every mode of every scenario for every seed."""

    scenarios: tuple[str, ...] = ('overtake', 't_intersection', 'crossroad')
    planners: tuple[str, ...] = ('constant_speed', 'rsa', 'emp')
    train_seeds: tuple[int, ...] = tuple(range(45))
    heldout_seeds: tuple[int, ...] = tuple(range(10_000, 10_015))
    data: PredictionDataConfig = field(default_factory=PredictionDataConfig)

    def __post_init__(self):
        shared = sorted(set(self.train_seeds) & set(self.heldout_seeds))
        if shared:
            raise ValueError(f'seeds {shared[:5]} are in both the training and held-out split')


def split_arrays(parts: Sequence[dict[str, np.ndarray]], roads: Sequence[RoadMap],
                 scenario_names: Sequence[str], planner_names: Sequence[str],
                 cfg: PredictionDataConfig) -> dict[str, np.ndarray]:
    """A whole split (module docstring) from per-episode samples (`episode_samples` plus
    seed, scenario, mode and planner arrays) and the scenarios' roads, e.g. to fine-tune on
    samples gathered during RL; `np.savez_compressed(path, **arrays)` writes it."""
    arrays = dict(concat_samples(parts, cfg))
    for key in ('seed', 'scenario', 'mode', 'planner'):
        arrays[key] = (np.concatenate([p[key] for p in parts]) if parts
                       else np.zeros(0, np.int64))
    chunks = [lane_chunks(road, cfg) for road in roads]
    c, k = max(len(p) for p, _ in chunks), cfg.lane_chunk_vectors + 1
    arrays['lane_points'] = np.zeros((len(chunks), c, k, 2), np.float32)
    arrays['lane_mask'] = np.zeros((len(chunks), c, k), np.bool_)
    for i, (p, m) in enumerate(chunks):
        arrays['lane_points'][i, :len(p)], arrays['lane_mask'][i, :len(m)] = p, m
    arrays['scenario_names'] = np.array(scenario_names)
    arrays['planner_names'] = np.array(planner_names)
    return arrays


def collect_split(cfg: CollectionConfig, seeds: Sequence[int]) -> dict[str, np.ndarray]:
    """Roll out the episodes of one split; the whole file's arrays (module docstring)."""
    from padai.planners import make_planner
    from padai.rollout import run_episode
    from padai.scenario import load_scenario
    from padai.sim import Simulator

    parts, roads = [], []
    for s_index, name in enumerate(cfg.scenarios):
        sim = Simulator(load_scenario(name))
        if abs(sim.scenario.dt_s - 0.1) > 1e-9:
            raise ValueError(f'{name}: the predictor works at dt 0.1 s, not {sim.scenario.dt_s}')
        roads.append(sim.road)
        for q_index, planner_name in enumerate(cfg.planners):
            planner = RecordingPlanner(make_planner(planner_name))
            for m_index, mode in enumerate(sim.scenario.mode_names):
                for seed in seeds:
                    record = run_episode(sim, planner, mode, seed)
                    part = episode_samples(planner.observations, record, cfg.data)
                    n = len(part['t_s'])
                    part.update(seed=np.full(n, seed, np.int64),
                                scenario=np.full(n, s_index, np.int64),
                                mode=np.full(n, m_index, np.int64),
                                planner=np.full(n, q_index, np.int64))
                    parts.append(part)
    return split_arrays(parts, roads, cfg.scenarios, cfg.planners, cfg.data)


def collect_dataset(out_dir: Path, cfg: CollectionConfig, command: str = '') -> dict:
    """Collect both splits into out_dir (train.npz, heldout.npz, dataset.json); returns the
    sidecar's content."""
    from padai.checkpoint import code_version
    from padai.scenario import load_scenario

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    meta = {'format': DATASET_FORMAT, 'code_version': code_version(), 'command': command,
            'scenarios': {s: list(load_scenario(s).mode_names) for s in cfg.scenarios},
            'planners': list(cfg.planners), 'config': asdict(cfg.data), 'splits': {}}
    for split, seeds in (('train', cfg.train_seeds), ('heldout', cfg.heldout_seeds)):
        t0 = time.perf_counter()
        arrays = collect_split(cfg, seeds)
        np.savez_compressed(out_dir / f'{split}.npz', **arrays)
        meta['splits'][split] = {'seeds': list(seeds), 'samples': int(len(arrays['t_s'])),
                                 'wall_s': round(time.perf_counter() - t0, 1)}
    (out_dir / 'dataset.json').write_text(json.dumps(meta, indent=1) + '\n')
    return meta


def load_split(path: Path) -> dict[str, np.ndarray]:
    """All arrays of one split file, checked against the schema's shapes."""
    with np.load(Path(path)) as data:
        arrays = {k: data[k] for k in data.files}
    n = len(arrays['t_s'])
    for key in ('history', 'others', 'ego', 'agent_size', 'future', 'origin', 'scenario'):
        if arrays[key].shape[0] != n:
            raise ValueError(f'{path}: {key} has {arrays[key].shape[0]} samples, not {n}')
    return arrays


def parse_seeds(text: str) -> tuple[int, ...]:
    """'0:40' (a range, end excluded), '3,5,8' or a mix ('0:10,20') -> seeds."""
    seeds: list[int] = []
    for part in text.split(','):
        lo, sep, hi = part.partition(':')
        seeds += list(range(int(lo), int(hi))) if sep else [int(lo)]
    if not seeds:
        raise ValueError(f'no seeds in {text!r}')
    return tuple(seeds)


def sample_count_by(arrays: dict[str, np.ndarray], key: str) -> dict[str, int]:
    """Samples per scenario or planner name (key 'scenario' or 'planner')."""
    names = arrays[f'{key}_names']
    return {str(names[i]): int(np.sum(arrays[key] == i)) for i in range(len(names))}
