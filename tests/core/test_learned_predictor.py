"""The learned predictor: its data (only what the ego observed, true futures, frames), training
(deterministic, learns), the Predictor protocol and the safety mechanism, checkpoints."""

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from padai.decision.primitives import frenet_state, generate
from padai.decision.safety import SafetyMechanism
from padai.evaluation.rollout import run_episode
from padai.learning.env import execute
from padai.learning.prediction_data import (collect_split, CollectionConfig, episode_samples,
                                            RecordingPlanner)
from padai.learning.predictor_training import (constant_velocity, displacement_metrics,
                                               predict_split, train, TrainConfig)
from padai.planners import make_planner
from padai.prediction.features import (from_agent_frame, PredictionDataConfig, rows_to_agent_frame,
                                       rows_to_world, to_agent_frame)
from padai.prediction.learned import LearnedPredictor, load_predictor, PredictorModelConfig
from padai.prediction.predictor import ConstantVelocityPredictor, Prediction
from padai.sim.simulator import Simulator
from padai.world.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
TINY = PredictorModelConfig(width=32, head_hidden=64, max_lanes=8)
DATA = PredictionDataConfig()


pytestmark = pytest.mark.usefixtures('one_thread')


@pytest.fixture(scope='module')
def episode():
    """A T-intersection episode in which the yielding car is hidden, then emerges."""
    sim = Simulator(load_scenario('t_intersection'))
    planner = RecordingPlanner(make_planner('rsa'))
    record = run_episode(sim, planner, 'yielding', 1)
    return sim, planner.observations, record


@pytest.fixture(scope='module')
def split():
    cfg = CollectionConfig(scenarios=('t_intersection', 'crossroad'), planners=('rsa',),
                           train_seeds=(3,), heldout_seeds=(4,))
    return collect_split(cfg, cfg.train_seeds)


@pytest.fixture(scope='module')
def checkpoint(split, tmp_path_factory):
    from padai.prediction.learned import save_predictor

    model, _ = train(split, TINY, TrainConfig(epochs=1, max_samples=512, seed=0),
                     log=lambda _: None)
    return save_predictor(tmp_path_factory.mktemp('ckpt') / 'p.pt', model, DATA, seed=0)


def test_samples_hold_only_what_the_ego_observed(episode):
    sim, observations, record = episode
    samples = episode_samples(observations, record, DATA)
    n = len(samples['t_s'])
    assert n > 50
    by_time = {round(o.t_s, 6): o for o in observations}
    hidden_steps = 0
    for i in range(n):
        step = record.steps[int(round(samples['t_s'][i] / 0.1))]
        j = int(np.flatnonzero(step.agent_ids == samples['agent_id'][i])[0])
        assert step.observed[j], 'a sample of an agent the ego did not see at that step'
        obs = by_time[round(samples['t_s'][i], 6)]
        agent = next(a for a in obs.agents if a.agent_id == samples['agent_id'][i])
        rows = samples['history'][i][samples['history_mask'][i]]
        np.testing.assert_allclose(rows_to_world(rows, samples['origin'][i], obs.t_s),
                                   np.column_stack([agent.history[:, :4],
                                                    np.remainder(agent.history[:, 4] + np.pi,
                                                                 2 * np.pi) - np.pi]),
                                   atol=2e-4)
    # The turning car was hidden for a while: none of those steps gave a sample of it.
    sampled = set(zip(np.round(samples['t_s'], 6), samples['agent_id']))
    for step in record.steps:
        for agent_id, seen in zip(step.agent_ids, step.observed):
            if not seen:
                hidden_steps += 1
                assert (round(step.t_s, 6), agent_id) not in sampled
    assert hidden_steps > 10


def test_schema_and_true_futures(split):
    n = len(split['t_s'])
    h, a, r, t = (DATA.history_rows, DATA.max_others, DATA.other_history_rows,
                  DATA.future_steps)
    shapes = {'history': ((n, h, 5), np.float32), 'history_mask': ((n, h), np.bool_),
              'others': ((n, a, r, 5), np.float32), 'others_mask': ((n, a, r), np.bool_),
              'ego': ((n, 4), np.float32), 'agent_size': ((n, 3), np.float32),
              'future': ((n, t, 2), np.float32), 'future_mask': ((n, t), np.bool_),
              'origin': ((n, 3), np.float64), 't_s': ((n,), np.float64),
              'agent_id': ((n,), np.int64), 'seed': ((n,), np.int64)}
    for key, (shape, dtype) in shapes.items():
        assert split[key].shape == shape and split[key].dtype == dtype, key
    assert split['lane_points'].shape[0] == 2 and split['lane_points'].shape[-1] == 2
    # Right-aligned: the last row is the sample time, at the frame's origin, heading +x.
    assert split['history_mask'][:, -1].all()
    np.testing.assert_allclose(split['history'][:, -1, :3], 0.0, atol=1e-6)
    np.testing.assert_allclose(split['history'][:, -1, 4], 0.0, atol=1e-6)
    # Physics: 0.1 s on, an agent has moved about v dt along its heading; a mask never
    # comes back once the agent has left.
    v = split['history'][:, -1, 3]
    ok = split['future_mask'][:, 0]
    assert np.all(np.abs(split['future'][ok, 0, 0] - 0.1 * v[ok]) < 0.1)
    assert np.all(np.abs(split['future'][ok, 0, 1]) < 0.1)
    assert not np.any(~split['future_mask'][:, :-1] & split['future_mask'][:, 1:])
    # No agent can cover more than 2 s at 20 m/s.
    assert np.all(np.hypot(*split['future'][..., :2].transpose(2, 0, 1)) < 40.0)


def test_agent_frame_round_trips():
    rng = np.random.default_rng(0)
    xy = rng.uniform(-300, 300, (50, 7, 2))
    origin = np.column_stack([rng.uniform(-300, 300, (50, 2)), rng.uniform(-4, 4, 50)])
    local = to_agent_frame(xy, origin[:, None, :])
    np.testing.assert_allclose(from_agent_frame(local, origin[:, None, :]), xy, atol=1e-9)
    # Distances are kept; a point 5 m ahead is (5, 0), 2 m to the left is (0, 2).
    np.testing.assert_allclose(np.hypot(*local.transpose(2, 0, 1)),
                               np.hypot(*(xy - origin[:, None, :2]).transpose(2, 0, 1)))
    o = np.array([10.0, -3.0, math.pi / 2])
    np.testing.assert_allclose(to_agent_frame(np.array([[10.0, 2.0], [8.0, -3.0]]), o),
                               [[5.0, 0.0], [0.0, 2.0]], atol=1e-12)
    rows = np.column_stack([np.arange(5) * 0.1, rng.uniform(-50, 50, (5, 2)),
                            rng.uniform(0, 15, 5), rng.uniform(-3, 3, 5)])
    back = rows_to_world(rows_to_agent_frame(rows, o, 0.4), o, 0.4)
    np.testing.assert_allclose(back[:, :4], rows[:, :4], atol=1e-9)
    np.testing.assert_allclose(np.cos(back[:, 4]), np.cos(rows[:, 4]), atol=1e-9)


def test_constant_velocity_baseline_is_the_projects_predictor(episode):
    _, observations, record = episode
    obs = next(o for o in observations if len(o.agents) >= 1 and o.t_s > 3.0)
    samples = episode_samples([obs], record, DATA)
    cv_local = constant_velocity(samples, DATA.future_steps)
    preds = ConstantVelocityPredictor().predict(obs.agents, obs.t_s, 2.0, 0.1)
    for i, agent_id in enumerate(samples['agent_id']):
        pred = next(p for p in preds if p.agent_id == agent_id)
        world = from_agent_frame(cv_local[i], samples['origin'][i])
        np.testing.assert_allclose(world, np.column_stack([pred.x_m, pred.y_m])[1:], atol=1e-6)


def test_displacement_metrics_by_hand():
    future = np.zeros((2, 20, 2))
    pred = np.zeros((2, 20, 2))
    pred[0, :, 0] = 0.1 * np.arange(1, 21)  # error grows 0.1 m a step
    mask = np.ones((2, 20), bool)
    mask[1, 15:] = False  # the second sample's future ends after 1.5 s
    m = displacement_metrics(pred, future, mask)
    assert m['samples_1s'] == 2 and m['samples_2s'] == 1
    assert m['fde_1s'] == pytest.approx(0.5 * 1.0)
    assert m['ade_1s'] == pytest.approx(0.5 * 0.55)
    assert m['ade_2s'] == pytest.approx(1.05) and m['fde_2s'] == pytest.approx(2.0)


@pytest.mark.slow
def test_tiny_training_is_deterministic_and_learns(split):
    cfg = TrainConfig(epochs=4, max_samples=384, batch_size=32, seed=7)
    a, losses_a = train(split, TINY, cfg, log=lambda _: None)
    b, losses_b = train(split, TINY, cfg, log=lambda _: None)
    assert losses_a == losses_b
    for (k, va), vb in zip(a.state_dict().items(), b.state_dict().values()):
        assert torch.equal(va, vb), k
    assert losses_a[-1] < 0.8 * losses_a[0]
    c, losses_c = train(split, TINY, replace(cfg, seed=8), log=lambda _: None)
    assert losses_c != losses_a


def test_checkpoint_is_plain_and_loads_weights_only(checkpoint):
    ckpt = torch.load(checkpoint, weights_only=True)
    assert ckpt['kind'] == 'padai_learned_predictor' and ckpt['seed'] == 0
    assert isinstance(ckpt['model_config'], dict) and isinstance(ckpt['normalisation'], dict)
    assert ckpt['data_config']['future_steps'] == 20
    model, data_cfg, _ = load_predictor(checkpoint)
    assert data_cfg == DATA and model.cfg == TINY


def test_learned_predictor_follows_the_protocol(checkpoint, episode, split):
    _, observations, record = episode
    predictor = LearnedPredictor.load(checkpoint)
    obs = max(observations, key=lambda o: len(o.agents))
    preds = predictor.predict(obs.agents, obs.t_s, 3.0, 0.1, observation=obs)
    assert [p.agent_id for p in preds] == [a.agent_id for a in obs.agents]
    for p, a in zip(preds, obs.agents):
        assert isinstance(p, Prediction) and p.probability == 1.0
        np.testing.assert_allclose(p.t_s, obs.t_s + 0.1 * np.arange(31), atol=1e-9)
        assert all(len(arr) == 31 for arr in (p.x_m, p.y_m, p.yaw_rad, p.v_mps))
        assert np.isfinite(p.x_m).all() and np.isfinite(p.v_mps).all()
        if a.time_since_seen_s == 0.0:  # it starts where the agent is
            assert (p.x_m[0], p.y_m[0]) == pytest.approx((a.x_m, a.y_m), abs=1e-9)
            assert p.v_mps[0] == pytest.approx(a.v_mps)
    # The bare protocol (no observation) and another step size work too.
    bare = predictor.predict(obs.agents, obs.t_s, 1.0, 0.05)
    assert len(bare) == len(obs.agents) and len(bare[0].t_s) == 21
    # What the predictor says at 0.1 s steps is what the trained network says on the dataset.
    samples = episode_samples([obs], record, DATA)
    samples.update(scenario=np.zeros(len(samples['t_s']), np.int64),
                   lane_points=split['lane_points'][:1], lane_mask=split['lane_mask'][:1])
    local = predict_split(predictor.model, samples)
    for i, agent_id in enumerate(samples['agent_id']):
        p = next(p for p in preds if p.agent_id == agent_id)
        np.testing.assert_allclose(from_agent_frame(local[i], samples['origin'][i]),
                                   np.column_stack([p.x_m, p.y_m])[1:21], atol=1e-4)


def test_plugs_into_the_safety_mechanism(checkpoint):
    sim = Simulator(load_scenario('t_intersection'))
    obs = sim.reset('yielding', 1)
    planner = make_planner('constant_speed')
    planner.reset(sim.scenario)
    while not obs.agents and obs.t_s < 10.0:  # drive until the side road's car is in view
        obs = sim.step(planner.plan(obs)).observation
    mech = SafetyMechanism(LearnedPredictor.load(checkpoint))
    assert obs.agents, 'nothing in view to predict'
    path = obs.road.route_path
    prim = generate(frenet_state(obs.ego, path), obs.ego.v_mps, 0.0, path, obs.t_s,
                    sim.scenario.ego.limits)
    ex = execute(sim, obs, prim, 1.0, mech)
    assert ex.steps >= 1 and ex.result.observation.t_s > obs.t_s
    assert ex.verdict.agent_id is not None  # the check ran on a learned prediction


def test_shipped_checkpoint_beats_constant_velocity():
    path = ROOT / 'models' / 'predictor.pt'
    if not path.exists():
        pytest.skip('no trained predictor shipped')
    assert path.stat().st_size < 2e6
    LearnedPredictor.load(path)
    report = json.loads(path.with_suffix('.json').read_text())
    held = report['metrics']['all']
    for key in ('ade_1s', 'fde_1s', 'ade_2s', 'fde_2s'):
        assert held['learned'][key] < held['constant_velocity'][key]
    assert not set(report['dataset']['splits']['train']['seeds']) & set(
        report['dataset']['splits']['heldout']['seeds'])


@pytest.mark.slow
def test_command_line_collects_and_trains(tmp_path, capsys):
    from padai.tools.cli import main

    data, out = tmp_path / 'data', tmp_path / 'p.pt'
    assert main(['collect-prediction-data', '--out', str(data), '--train-seeds', '0',
                 '--heldout-seeds', '1', '--scenarios', 't_intersection', '--planners',
                 'rsa']) == 0
    meta = json.loads((data / 'dataset.json').read_text())
    assert meta['splits']['train']['seeds'] == [0] and meta['splits']['heldout']['seeds'] == [1]
    assert meta['command'].startswith('padai ')
    assert main(['train-predictor', '--data', str(data), '--out', str(out), '--epochs', '1',
                 '--max-samples', '64', '--timing-episodes', '0']) == 0
    assert 'constant_velocity' in capsys.readouterr().out
    report = json.loads(out.with_suffix('.json').read_text())
    assert report['train_samples'] == 64 and report['metrics']['all']['learned']
    LearnedPredictor.load(out)
