"""The gymnasium environment: API conformance, seeding, rewards and outcomes, ablation
switches, and the arrival-offset curriculum."""

import dataclasses
import pickle
import time
import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from padai.decision.policy_io import EnvConfig, REWARD_TERMS, RewardConfig
from padai.decision.primitives import frenet_state, generate
from padai.decision.safety import SafetyMechanism
from padai.learning.env import execute, PadaiEnv
from padai.perception.vectors import ObservationConfig
from padai.prediction.predictor import ConstantVelocityPredictor
from padai.sim.simulator import Simulator
from padai.types import Outcome
from padai.world.scenario import load_scenario
from padai.world.traffic import ARRIVAL_FOCUS_HALF_WIDTH_S, focused_offset


def speed_action(env, v_mps, d_m=0.0):
    return env.end_conditions.to_action(v_mps, d_m).astype(np.float32)


def run(env, actions, **reset):
    """(observations, rewards, infos) of a reset and a fixed action sequence (until the end)."""
    obs, info = env.reset(**reset)
    out = [(obs, None, info)]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append((obs, r, info))
        if term or trunc:
            break
    return out


@pytest.mark.parametrize('representation', ['vector', 'grid'])
def test_check_env_passes(representation):
    cfg = EnvConfig(scenario='overtake',
                    observation=ObservationConfig(representation=representation))
    env = PadaiEnv(cfg)
    with warnings.catch_warnings():
        warnings.filterwarnings('ignore', message='.*render modes.*')
        check_env(env)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert pickle.loads(pickle.dumps(cfg)) == cfg  # picklable for parallel runners


def test_same_seed_same_observations_and_rewards():
    rng = np.random.default_rng(3)
    actions = rng.uniform(-1, 1, (30, 2)).astype(np.float32)
    a = run(PadaiEnv(EnvConfig(scenario='crossroad')), actions, seed=11)
    b = run(PadaiEnv(EnvConfig(scenario='crossroad')), actions, seed=11)
    assert len(a) == len(b) > 2
    for (oa, ra, ia), (ob, rb, ib) in zip(a, b):
        assert ra == rb and ia == ib
        for key in oa:
            np.testing.assert_array_equal(oa[key], ob[key])
    c = run(PadaiEnv(EnvConfig(scenario='crossroad')), actions, seed=12)
    assert (a[0][2]['sim_seed'], a[0][2]['mode']) != (c[0][2]['sim_seed'], c[0][2]['mode'])


def test_modes_are_drawn_evenly_from_the_seed_unless_given():
    env = PadaiEnv(EnvConfig(scenario='t_intersection'))
    drawn = [env.reset(seed=s)[1]['mode'] for s in range(200)]
    counts = [drawn.count(m) for m in env.scenario.mode_names]
    assert min(counts) > 30  # 50 expected each
    assert env.reset(seed=0, options={'mode': 'yielding'})[1]['mode'] == 'yielding'


def test_collision_is_penalised_and_terminates():
    env = PadaiEnv(EnvConfig(scenario='t_intersection', use_safety=False))
    for seed in range(20):
        env.reset(seed=seed, options={'mode': 'late'})
        while True:
            _, reward, term, trunc, info = env.step(speed_action(env, 10.0))
            if term or trunc:
                break
        if info['outcome'] == 'collision':
            break
    else:
        raise AssertionError('the constant-speed ego never collided')
    assert term and not trunc and env.sim.outcome is Outcome.COLLISION
    assert reward == RewardConfig().collision == info['reward_terms']['collision'] == -10.0
    assert info['reward_terms']['progress'] == info['reward_terms']['goal'] == 0.0


def test_stopping_at_the_intersection_times_out_as_truncation():
    env = PadaiEnv(EnvConfig(scenario='t_intersection'))
    env.reset(seed=0, options={'mode': 'none'})
    for _ in range(100):
        obs, reward, term, trunc, info = env.step(np.array([-1.0, 0.0], dtype=np.float32))
        if term or trunc:
            break
    assert trunc and not term and info['outcome'] == 'timeout'
    assert info['t_s'] == pytest.approx(env.scenario.timeout_s)
    assert env.sim.ego.v_mps < 0.1 and env.sim.ego.s_m < env.scenario.ego.goal_s_m


@pytest.mark.slow
def test_reward_terms_sum_to_the_reward_and_follow_the_outcome():
    env = PadaiEnv(EnvConfig(scenario='overtake'))
    rng = np.random.default_rng(0)
    seen = set()
    for seed in range(4):
        env.reset(seed=seed)
        while True:
            obs, reward, term, trunc, info = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
            terms = info['reward_terms']
            assert set(terms) == set(REWARD_TERMS)
            assert reward == pytest.approx(sum(terms.values()))
            if info['risky']:
                assert terms['progress'] == 0.0
            elif info['outcome'] in ('running', 'success', 'timeout'):
                # Progress at the limit for a whole step is worth 1.
                assert 0.0 <= terms['progress'] <= 1.0 + 1e-6
            seen.add('risky' if info['risky'] else 'full')
            if term or trunc:
                seen.add(info['outcome'])
                break
    assert {'risky', 'full'} <= seen


def test_goal_bonus():
    env = PadaiEnv(EnvConfig(scenario='crossroad'))
    steps = run(env, [speed_action(env, 12.0)] * 40, seed=0, options={'mode': 'none'})
    _, reward, info = steps[-1]
    assert info['outcome'] == 'success'
    assert info['reward_terms']['goal'] == 10.0 and reward > 10.0


@pytest.mark.parametrize('t_exec_s', [0.1, 0.5, 1.0, 2.0])
def test_every_ablation_t_exec_runs(t_exec_s):
    env = PadaiEnv(EnvConfig(scenario='overtake', t_exec_s=t_exec_s))
    env.reset(seed=1, options={'mode': 'none'})
    for _ in range(5):
        t0 = env.sim.t
        _, _, term, trunc, info = env.step(speed_action(env, 10.0))
        if info['fully_executed']:
            assert info['sim_steps'] == round(t_exec_s / 0.1)
            assert info['t_s'] - t0 == pytest.approx(t_exec_s)
        assert not term and not trunc


def test_without_safety_no_mechanism_runs():
    env = PadaiEnv(EnvConfig(scenario='overtake', use_safety=False))
    assert env.mechanism is None
    steps = run(env, [speed_action(env, 15.0, 3.5)] * 10, seed=2, options={'mode': 'early'})
    assert all(info['rss_rule'] == '' for _, _, info in steps[1:])


def test_curriculum_bias_falls_linearly_to_zero():
    env = PadaiEnv(EnvConfig(scenario='crossroad', curriculum_start_bias=0.8,
                             curriculum_episodes=4))
    biases = [env.reset(seed=s)[1]['arrival_bias'] for s in range(6)]
    np.testing.assert_allclose(biases, [0.8, 0.6, 0.4, 0.2, 0.0, 0.0])
    assert env.reset(seed=0, options={'arrival_bias': 1.0})[1]['arrival_bias'] == 1.0


def test_focused_offset_concentrates_near_zero_and_bias_zero_is_the_plain_draw():
    u = np.random.default_rng(0).random(20000)
    lo, hi = -1.5, 0.5
    plain = np.array([focused_offset(x, (lo, hi), 0.0) for x in u])
    np.testing.assert_array_equal(plain, lo + (hi - lo) * u)  # scenario.sample, bit for bit
    half = np.array([focused_offset(x, (lo, hi), 0.5) for x in u])
    full = np.array([focused_offset(x, (lo, hi), 1.0) for x in u])
    w = ARRIVAL_FOCUS_HALF_WIDTH_S
    assert np.abs(full).max() <= w + 1e-12
    near = np.mean(np.abs(half) <= w)
    assert near == pytest.approx(0.5 + 0.5 * 2 * w / (hi - lo), abs=0.02)
    assert lo <= half.min() and half.max() <= hi
    assert (np.diff(full[np.argsort(u)]) >= 0).all()  # monotone in u: one draw, one offset


def test_arrival_bias_keeps_the_draws_and_moves_only_hidden_agents():
    sc = load_scenario('t_intersection')
    a, b, c = Simulator(sc), Simulator(sc), Simulator(sc)
    a.reset('late', 4)
    b.reset('late', 4, arrival_bias=0.0)
    c.reset('late', 4, arrival_bias=1.0)
    assert a.ego == b.ego == c.ego
    for x, y, z in zip(a.traffic.agents, b.traffic.agents, c.traffic.agents):
        assert (x.s_m, x.v_mps, x.spawn_time_s) == (y.s_m, y.v_mps, y.spawn_time_s)
        assert x.desired_speed_mps == z.desired_speed_mps  # same draw sequence
    with pytest.raises(ValueError, match='arrival_bias'):
        a.reset('late', 4, arrival_bias=1.5)


def test_env_with_curriculum_zero_reproduces_the_plain_simulator():
    cfg = EnvConfig(scenario='crossroad', curriculum_start_bias=0.0, curriculum_episodes=10)
    env = PadaiEnv(cfg)
    rng = np.random.default_rng(5)
    actions = rng.uniform(-1, 1, (25, 2))
    steps = run(env, actions, seed=9)
    info0 = steps[0][2]
    assert info0['arrival_bias'] == 0.0
    sc = load_scenario('crossroad')
    sim = Simulator(sc)
    obs = sim.reset(info0['mode'], info0['sim_seed'])
    mech = SafetyMechanism(ConstantVelocityPredictor(), cfg.safety)
    ends = env.end_conditions
    for a in actions[:len(steps) - 1]:
        v, d = ends.from_action(a)
        path = obs.road.route_path
        prim = generate(frenet_state(obs.ego, path), v, d, path, obs.t_s, sc.ego.limits)
        ex = execute(sim, obs, prim, cfg.t_exec_s, mech)
        obs = ex.result.observation
        if ex.result.outcome is not Outcome.RUNNING:
            break
    ra, rb = env.sim.record.steps, sim.record.steps
    assert len(ra) == len(rb)
    for x, y in zip(ra, rb):
        assert x.ego == y.ego
        np.testing.assert_array_equal(x.agent_states, y.agent_states)


def test_step_time(capsys):
    env = PadaiEnv(EnvConfig(scenario='crossroad'))
    rng = np.random.default_rng(1)
    times = []
    for seed in range(3):
        env.reset(seed=seed, options={'mode': 'both'})
        while True:
            t0 = time.perf_counter()
            *_, term, trunc, _ = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
            times.append(time.perf_counter() - t0)
            if term or trunc:
                break
    with capsys.disabled():
        print(f'\nPadaiEnv.step (crossroad, t_exec 1 s, safety on): '
              f'mean {1e3 * np.mean(times):.1f} ms, p95 {1e3 * np.percentile(times, 95):.1f} ms '
              f'over {len(times)} steps')
    assert np.median(times) < 0.1  # generous: ~5 ms on the development machine


def test_bad_configs_are_refused():
    with pytest.raises(ValueError, match='t_exec_s'):
        EnvConfig(t_exec_s=5.0)
    with pytest.raises(ValueError, match='curriculum_start_bias'):
        EnvConfig(curriculum_start_bias=2.0)
    with pytest.raises(ValueError, match='modes'):
        PadaiEnv(dataclasses.replace(EnvConfig(), modes=('nope',)))


def test_time_cost_is_charged_per_second_on_every_step():
    reward = RewardConfig(time_cost_per_s=0.1)
    plain, costed = (PadaiEnv(EnvConfig(scenario='overtake', reward=r))
                     for r in (RewardConfig(), reward))
    a = np.array([0.3, 0.0], dtype=np.float32)
    plain.reset(seed=3)
    costed.reset(seed=3)
    for _ in range(5):
        _, r0, *_, i0 = plain.step(a)
        _, r1, *_, i1 = costed.step(a)
        assert i0['reward_terms']['time'] == 0.0
        assert i1['reward_terms']['time'] == pytest.approx(-0.1 * 1.0)  # one 1 s step
        assert r1 == pytest.approx(r0 - 0.1)


def test_sensor_ranges_give_one_simulator_each_drawn_at_reset():
    """`sensor_ranges_m`: a simulator per range, one drawn at each reset (the same for the same
    seed); without it, one simulator with the scenario's own range and the draws of before."""
    env = PadaiEnv(EnvConfig(scenario='crossroad', sensor_ranges_m=(40.0, 80.0)))
    assert [s.perception.range_m for s in env.sims] == [40.0, 80.0]
    assert env.sims[1].scenario is env.scenario  # the scenario's own range: the same file
    drawn = []
    for k in range(12):
        env.reset(seed=k)
        drawn.append(env.sim.perception.range_m)
        region = env._obs.visible_region
        reach = np.linalg.norm(region - env._obs.sensor_xy, axis=1).max()
        assert reach <= env.sim.perception.range_m + 1e-6
    assert set(drawn) == {40.0, 80.0}
    again = PadaiEnv(EnvConfig(scenario='crossroad', sensor_ranges_m=(40.0, 80.0)))
    assert [again.reset(seed=k)[1]['sim_seed'] for k in range(3)] == \
        [env.reset(seed=k)[1]['sim_seed'] for k in range(3)]
    plain = PadaiEnv(EnvConfig(scenario='crossroad'))
    assert len(plain.sims) == 1 and plain.sim.perception.range_m == 80.0
    with pytest.raises(ValueError, match='sensor_ranges_m'):
        EnvConfig(sensor_ranges_m=(0.0,))


def test_several_scenarios_are_drawn_at_reset_with_their_own_settings():
    """`also_scenarios`: one of the scenarios drawn at each reset (the same for the same seed),
    each with its own modes, end conditions and reward scale, and the sensor ranges for every
    one; a one-scenario environment draws as it did before (its seeds and modes unchanged)."""
    cfg = EnvConfig(scenario='overtake', also_scenarios=('t_intersection', 'crossroad'),
                    sensor_ranges_m=(45.0, 80.0))
    env = PadaiEnv(cfg)
    assert [w.scenario.name for w in env.worlds] == ['overtake', 't_intersection', 'crossroad']
    assert all(len(w.sims) == 2 for w in env.worlds)
    drawn = []
    for k in range(24):
        obs, info = env.reset(seed=k)
        assert info['scenario'] == env.scenario.name == env.sim.scenario.name
        assert info['mode'] in env.scenario.modes
        assert env.end_conditions is env.world.end_conditions
        assert set(obs) == set(env.observation_space.spaces)
        drawn.append((info['scenario'], info['mode'], env.sim.perception.range_m))
    assert {d[0] for d in drawn} == {'overtake', 't_intersection', 'crossroad'}
    assert {d[2] for d in drawn} == {45.0, 80.0}
    again = PadaiEnv(cfg)
    assert [(i['scenario'], i['mode']) for i in (again.reset(seed=k)[1] for k in range(24))] == \
        [d[:2] for d in drawn]
    _, _, _, _, info = env.step(np.zeros(2, dtype=np.float32))
    assert info['sim_steps'] >= 1
    # One scenario: the draws of the code before several scenarios existed (measured there).
    one = PadaiEnv(EnvConfig(scenario='crossroad', sensor_ranges_m=(45.0, 80.0)))
    assert [(i['mode'], i['sim_seed'] % 1000, one.sim.perception.range_m)
            for i in (one.reset(seed=k)[1] for k in range(6))] == [
        ('right', 614, 80.0), ('right', 991, 80.0), ('left', 647, 45.0), ('none', 731, 45.0),
        ('both', 974, 80.0), ('both', 675, 45.0)]
    with pytest.raises(ValueError, match='modes'):
        PadaiEnv(EnvConfig(scenario='overtake', also_scenarios=('crossroad',), modes=('none',)))
