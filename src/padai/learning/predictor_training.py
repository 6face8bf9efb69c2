"""Training and evaluation of the learned predictor (`padai train-predictor`).

    padai collect-prediction-data --out out/prediction_data_v2 --train-seeds 0:45 \\
        --heldout-seeds 10000:10015 --stride 3 --planners constant_speed,rsa,emp
    padai train-predictor --data out/prediction_data_v2 --out models/predictor.pt --epochs 12 \\
        --seed 0 --threads 1

(one torch thread: on a shared 2-core machine two threads were several times slower).

The loss is the mean Euclidean error over the valid future points of each sample (its ADE),
averaged over the batch, minimised with AdamW and a cosine learning-rate decay. Everything
random (initialisation, shuffling, context dropout) comes from `TrainConfig.seed`, so a run
is reproducible on the same machine and thread count. `--init CKPT` starts from a trained
checkpoint (its model and data settings) instead, to fine-tune it on other data, e.g. samples
gathered during RL with `prediction_data.episode_samples`.

Metrics (held-out split, `displacement_metrics`): for a horizon h (1 s, 2 s), over the samples
whose true future is known up to h: ADE_h, the mean over samples of the mean error over the
points 0.1 s .. h, and FDE_h, the mean error at h [m]. The constant-velocity baseline keeps
the last observed speed and heading (`ConstantVelocityPredictor`), i.e. (v tau, 0) in the
agent frame.
"""

from __future__ import annotations

import json
import math
import shlex
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from padai.evaluation.rollout import run_episode
from padai.learning.prediction_data import load_split, RecordingPlanner
from padai.model.checkpoint import code_version
from padai.planners import make_planner
from padai.prediction.features import PredictionDataConfig
from padai.prediction.learned import (build_features, LearnedPredictor, load_predictor,
                                      model_config_from, PredictorModelConfig, save_predictor,
                                      to_tensors, TrajectoryPredictorNet)
from padai.sim.simulator import Simulator
from padai.world.scenario import list_scenarios, load_scenario

HORIZONS_S = (1.0, 2.0)


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation settings."""

    epochs: int = 12
    """Passes over the training split."""
    batch_size: int = 256
    """Samples per gradient step."""
    lr: float = 2e-3
    """Peak learning rate (cosine decay to 5 % of it over the run)."""
    weight_decay: float = 1e-4
    """AdamW weight decay."""
    grad_clip: float = 1.0
    """Gradient norm clip."""
    context_dropout: float = 0.15
    """Share of training samples whose ego and lanes are hidden, so that a call without the
    observation (the bare protocol) stays in the training distribution."""
    max_samples: int = 0
    """Use only the first this many training samples (0: all), for quick runs."""
    seed: int = 0
    """Seed of initialisation, shuffling and context dropout."""


def displacement_metrics(pred: np.ndarray, future: np.ndarray, mask: np.ndarray,
                         dt_s: float = 0.1) -> dict[str, float]:
    """ADE and FDE [m] at each horizon of HORIZONS_S (module docstring) of predictions
    [N, T, 2] against true futures [N, T, 2] with validity [N, T]; `samples_<h>s` counts the
    samples each is over."""
    err = np.hypot(pred[..., 0] - future[..., 0], pred[..., 1] - future[..., 1])  # [N, T]
    out = {}
    for h_s in HORIZONS_S:
        h = int(round(h_s / dt_s))
        full = mask[:, :h].all(axis=1)
        tag = f'{h_s:g}s'
        out[f'ade_{tag}'] = float(err[full, :h].mean()) if full.any() else math.nan
        out[f'fde_{tag}'] = float(err[full, h - 1].mean()) if full.any() else math.nan
        out[f'samples_{tag}'] = int(full.sum())
    return out


def constant_velocity(arrays: dict[str, np.ndarray], steps: int, dt_s: float = 0.1
                      ) -> np.ndarray:
    """The constant-velocity future [N, T, 2] in each agent's frame [m]."""
    tau = dt_s * np.arange(1, steps + 1)
    v = arrays['history'][:, -1, 3].astype(np.float64)
    return np.stack([v[:, None] * tau, np.zeros((len(v), steps))], axis=-1)


def _lanes_of(arrays: dict[str, np.ndarray]) -> tuple[torch.Tensor, torch.Tensor]:
    return torch.from_numpy(arrays['lane_points']), torch.from_numpy(arrays['lane_mask'])


@torch.no_grad()
def predict_split(model: TrajectoryPredictorNet, arrays: dict[str, np.ndarray],
                  context: bool = True, batch_size: int = 2048) -> np.ndarray:
    """The model's futures [N, T, 2] (agent frame) for every sample of a split."""
    model.eval()
    points, mask = _lanes_of(arrays)
    scen = torch.from_numpy(arrays['scenario'])
    out = []
    for lo in range(0, len(arrays['t_s']), batch_size):
        idx = slice(lo, lo + batch_size)
        batch = to_tensors(arrays, idx)
        s = scen[idx]
        feats = build_features(batch, points[s], mask[s], torch.full((len(s),), context),
                               model.cfg)
        out.append(model(feats).double().numpy())
    return np.concatenate(out) if out else np.zeros((0, model.cfg.future_steps, 2))


def evaluate_split(model: TrajectoryPredictorNet, arrays: dict[str, np.ndarray]) -> dict:
    """Metrics of the model (with and without context) and of constant velocity, over the
    whole split and per scenario."""
    steps = model.cfg.future_steps
    preds = {'learned': predict_split(model, arrays, True),
             'learned_no_context': predict_split(model, arrays, False),
             'constant_velocity': constant_velocity(arrays, steps, model.cfg.dt_s)}
    future, fmask = arrays['future'], arrays['future_mask']
    result = {'all': {k: displacement_metrics(p, future, fmask) for k, p in preds.items()}}
    for i, name in enumerate(arrays['scenario_names']):
        sel = arrays['scenario'] == i
        result[str(name)] = {k: displacement_metrics(p[sel], future[sel], fmask[sel])
                             for k, p in preds.items()}
    return result


def train(train_arrays: dict[str, np.ndarray], model_cfg: PredictorModelConfig,
          cfg: TrainConfig, init: TrajectoryPredictorNet | None = None,
          log=print) -> tuple[TrajectoryPredictorNet, list[float]]:
    """Train (or, from `init`, fine-tune) on a split; returns the model and the mean loss of
    each epoch [m]."""
    torch.manual_seed(cfg.seed)
    gen = torch.Generator().manual_seed(cfg.seed)
    model = TrajectoryPredictorNet(model_cfg)
    if init is not None:
        model.load_state_dict(init.state_dict())
    n = len(train_arrays['t_s']) if cfg.max_samples <= 0 else min(
        cfg.max_samples, len(train_arrays['t_s']))
    data = to_tensors(train_arrays, slice(0, n))
    future = torch.from_numpy(train_arrays['future'][:n])
    fmask = torch.from_numpy(train_arrays['future_mask'][:n])
    scen = torch.from_numpy(train_arrays['scenario'][:n])
    points, lane_mask = _lanes_of(train_arrays)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    per_epoch = -(-n // cfg.batch_size)
    total = max(1, cfg.epochs * per_epoch)
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda k: 0.05 + 0.95 * 0.5 * (1.0 + math.cos(math.pi * min(k, total) / total)))
    losses = []
    for epoch in range(cfg.epochs):
        model.train()
        order = torch.randperm(n, generator=gen)
        running, t0 = 0.0, time.perf_counter()
        for lo in range(0, n, cfg.batch_size):
            idx = order[lo:lo + cfg.batch_size]
            batch = {k: v[idx] for k, v in data.items()}
            context = torch.rand(len(idx), generator=gen) >= cfg.context_dropout
            feats = build_features(batch, points[scen[idx]], lane_mask[scen[idx]], context,
                                   model_cfg)
            pred = model(feats)  # [B, T, 2]
            err = torch.sqrt(((pred - future[idx]) ** 2).sum(-1) + 1e-6)  # [B, T]
            m = fmask[idx].float()
            loss = ((err * m).sum(-1) / m.sum(-1).clamp(min=1.0)).mean()
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
            opt.step()
            sched.step()
            running += loss.item() * len(idx)
        losses.append(running / n)
        log(f'epoch {epoch + 1}/{cfg.epochs}: losses/ade_m {losses[-1]:.4f} '
            f'({time.perf_counter() - t0:.1f} s)')
    return model.eval(), losses


def time_predict_calls(predictor: LearnedPredictor, episodes: int = 1, seed: int = 10_000
                       ) -> dict[str, float]:
    """Wall time of `predictor.predict` [ms] (1 s horizon at 0.1 s, with the observation) at
    every step of `episodes` RSA episodes of every mode of every scenario that has agents."""

    times, agents = [], []
    for name in list_scenarios():
        sim = Simulator(load_scenario(name))
        planner = RecordingPlanner(make_planner('rsa'))
        for mode in sim.scenario.mode_names:
            for e in range(episodes):
                run_episode(sim, planner, mode, seed + e)
                for obs in planner.observations:
                    if not obs.agents:
                        continue
                    t0 = time.perf_counter()
                    predictor.predict(obs.agents, obs.t_s, 1.0, 0.1, observation=obs)
                    times.append(1e3 * (time.perf_counter() - t0))
                    agents.append(len(obs.agents))
    t = np.array(times)
    return {'calls': len(t), 'mean_agents': float(np.mean(agents)),
            'p50_ms': float(np.percentile(t, 50)), 'p99_ms': float(np.percentile(t, 99)),
            'mean_ms': float(t.mean())}


def format_metrics(metrics: dict) -> str:
    """A markdown table: predictor rows, ADE/FDE at 1 s and 2 s columns, per split part."""
    lines = ['| part | predictor | ADE 1 s | FDE 1 s | ADE 2 s | FDE 2 s | samples (2 s) |',
             '|---|---|---:|---:|---:|---:|---:|']
    for part, rows in metrics.items():
        for name, m in rows.items():
            lines.append(f'| {part} | {name} | {m["ade_1s"]:.3f} | {m["fde_1s"]:.3f} | '
                         f'{m["ade_2s"]:.3f} | {m["fde_2s"]:.3f} | {m["samples_2s"]} |')
    return '\n'.join(lines)


def run_training(data_dir: Path, out: Path, cfg: TrainConfig, init: Path | None = None,
                 command: str = '', timing_episodes: int = 1) -> dict:
    """Train on data_dir/train.npz, evaluate on data_dir/heldout.npz, time `predict` calls
    over `timing_episodes` episodes a mode (0: skip), write the checkpoint and a JSON report
    beside it (out with suffix .json); returns the report."""
    data_dir = Path(data_dir)
    meta = json.loads((data_dir / 'dataset.json').read_text())
    data_cfg = PredictionDataConfig(**meta['config'])
    start, model_cfg = None, PredictorModelConfig()
    if init is not None:
        start, init_data_cfg, ckpt = load_predictor(init)
        model_cfg = model_config_from(ckpt['model_config'])
        if init_data_cfg != data_cfg:
            raise ValueError(f'{init}: trained on data of another layout than {data_dir}')
    t0 = time.perf_counter()
    train_arrays = load_split(data_dir / 'train.npz')
    model, losses = train(train_arrays, model_cfg, cfg, start)
    train_s = time.perf_counter() - t0
    heldout = load_split(data_dir / 'heldout.npz')
    metrics = evaluate_split(model, heldout)
    print(format_metrics(metrics))

    report = {'command': command, 'code_version': code_version(),
              'dataset': {'dir': str(data_dir), **meta},
              'train_config': asdict(cfg), 'init': None if init is None else str(init),
              'train_samples': int(min(len(train_arrays['t_s']), cfg.max_samples or 1e18)),
              'heldout_samples': int(len(heldout['t_s'])), 'epoch_losses_m': losses,
              'train_wall_s': round(train_s, 1), 'torch_threads': torch.get_num_threads(),
              'parameters': sum(p.numel() for p in model.parameters()), 'metrics': metrics}
    save_predictor(out, model, data_cfg, cfg.seed, train_config=asdict(cfg), metrics=metrics,
                   epoch_losses_m=losses)
    report['checkpoint_bytes'] = Path(out).stat().st_size
    print(f'wrote {out} ({report["checkpoint_bytes"] / 1e3:.0f} kB, {report["parameters"]} '
          f'parameters)')
    if timing_episodes > 0:
        call = time_predict_calls(LearnedPredictor.load(out), timing_episodes)
        report['predict_call'] = call
        print(f'predict: p50 {call["p50_ms"]:.2f} ms, p99 {call["p99_ms"]:.2f} ms over '
              f'{call["calls"]} calls ({call["mean_agents"]:.2f} agents a call)')
    Path(out).with_suffix('.json').write_text(json.dumps(report, indent=1) + '\n')
    return report


def command_line() -> str:
    """The command being run, as a shell would show it."""
    return 'padai ' + shlex.join(sys.argv[1:]) if sys.argv else ''
