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

from padai.evaluation.rollout import run_episode
from padai.model.checkpoint import code_version
from padai.planners import make_planner
from padai.prediction.features import (agent_inputs, lane_chunks, PredictionDataConfig,
                                       to_agent_frame)
from padai.sim.simulator import EpisodeRecord, Simulator
from padai.types import Observation
from padai.world.road import RoadMap
from padai.world.scenario import load_scenario

DATASET_FORMAT = 1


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
