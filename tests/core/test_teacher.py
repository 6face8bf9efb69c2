"""The scripted overtake teacher and behaviour cloning (`padai.learning.teacher`), and `padai train
--teacher`: the teacher probes and passes, waits for an oncoming car it sees, and cloning moves
the actor towards its actions, the same way for the same seed."""

import csv
import dataclasses
import json
from functools import partial

import numpy as np
import pytest
import torch
from policy_checkpoints import TINY_RUN, train_cli

from padai.decision.policy_io import EnvConfig
from padai.learning.env import PadaiEnv
from padai.learning.teacher import (behaviour_clone, collect, OvertakeTeacher, PretrainConfig,
                                   SoapTeacher)
from padai.model import build_actor_critic, obs_to_torch, PolicyConfig
from padai.world.scenario import load_scenario

# Benchmark v1's overtake, the teacher's (and the shipped policy's) home: its 100 m sensor sees
# the opposing lane clear for the teacher's 95 m. Benchmark v2's 50 m sensor never does, so
# there the teacher follows the truck (test below).
OVERTAKE = EnvConfig(scenario='v1/overtake')


def drive(mode: str, seed: int, config: EnvConfig = OVERTAKE) -> tuple[dict, list]:
    """One clean teacher episode; (last info, [(t, s, d, v, truck_s)] per decision)."""
    env, teacher = PadaiEnv(config), OvertakeTeacher()
    env.reset(seed=seed, options={'mode': mode})
    trace, done, info = [], False, {}
    while not done:
        obs = env.last_observation
        truck = [a for a in obs.agents if a.agent_class == 'truck']
        path = obs.road.route_path
        truck_s = (float(path.project_point(truck[0].x_m, truck[0].y_m, obs.ego.s_m)[0])
                   if truck else None)
        trace.append((obs.t_s, obs.ego.s_m, obs.ego.d_m, obs.ego.v_mps, truck_s))
        _, _, terminated, truncated, info = env.step(
            env.end_conditions.to_action(*teacher(obs)))
        done = terminated or truncated
    return info, trace


def test_teacher_probes_then_overtakes_when_nobody_comes():
    info, trace = drive('none', seed=0)
    assert info['outcome'] == 'success'
    d = np.array([row[2] for row in trace])
    # It nudges out inside its own lane first (probing), later drives in the opposing lane...
    probing = np.flatnonzero((d > 0.5) & (d < 1.2))
    out = np.flatnonzero(d > 3.0)
    assert len(probing) and len(out) and probing[0] < out[0]
    # ...and gets past the truck: ahead of it, back in its lane, long before following would.
    ahead = [row for row in trace if row[4] is not None and row[1] > row[4] + 10.0]
    assert ahead and abs(trace[-1][2]) < 0.5
    assert info['t_s'] < 25.0  # following a 4-6 m/s truck for 200 m takes 33 s or more


def test_teacher_follows_where_the_sensor_cannot_see_the_lane_clear():
    """Benchmark v2's overtake (50 m sensor): the opposing lane is never seen clear for 95 m,
    so the teacher probes but never pulls out, and follows the truck to the goal."""
    assert load_scenario('overtake').sensor.range_m < OvertakeTeacher().clear_m
    info, trace = drive('none', seed=0, config=EnvConfig(scenario='overtake'))
    assert info['outcome'] == 'success'
    assert max(row[2] for row in trace) < 2.0  # never out in the opposing lane


def test_teacher_does_not_commit_while_the_opposing_lane_is_not_seen_clear():
    env, teacher = PadaiEnv(OVERTAKE), OvertakeTeacher()
    env.reset(seed=0, options={'mode': 'none'})
    obs = env.last_observation  # start: the truck hides the opposing lane ahead
    assert teacher.opposing_clear_m(obs, 3.5) < teacher.clear_m
    v, d = teacher(obs)
    assert d == teacher.probe_offset_m and v <= obs.ego.v_mps


def test_teacher_never_asks_for_an_infeasible_lateral_move():
    env, teacher = PadaiEnv(OVERTAKE), OvertakeTeacher()
    env.reset(seed=0, options={'mode': 'none'})
    obs = env.last_observation
    parked = dataclasses.replace(obs, ego=dataclasses.replace(obs.ego, v_mps=0.0, a_mps2=0.0))
    wanted = teacher.wanted(parked)
    assert wanted[1] == teacher.probe_offset_m  # from standstill: infeasible (a pivot)
    assert teacher(parked) == (wanted[0], parked.ego.d_m)


@pytest.mark.slow
def test_soap_teacher_caps_its_plan_where_the_mechanism_refuses_and_resets_per_episode():
    """T-intersection, `early`, validation seed 2001: the side car comes out in front of the
    ego and drives ahead of it. SOAP's plan speeds up behind it, a primitive the mechanism
    refuses (RSS against that car); the teacher asks for less, and the episode
    succeeds instead of braking and asking again until the timeout."""
    env, teacher = PadaiEnv(EnvConfig(scenario='t_intersection')), SoapTeacher()
    resets = []
    reset = teacher.planner.reset
    teacher.planner.reset = lambda scenario: (resets.append(env.last_observation.t_s),
                                              reset(scenario))
    outcomes, capped = [], 0
    for mode, seed in (('early', 2001), ('none', 2000)):
        env.reset(options={'mode': mode, 'sim_seed': seed})
        done, info = False, {}
        while not done:
            obs = env.last_observation
            v, d = teacher(obs)
            assert 0.0 <= v <= teacher.plan_speed_mps + 1e-9
            capped += v < teacher.plan_speed_mps - 1e-9
            _, _, terminated, truncated, info = env.step(env.end_conditions.to_action(v, d))
            done = terminated or truncated
        outcomes.append(info['outcome'])
    assert outcomes == ['success', 'success']
    assert resets == [0.0, 0.0]  # the planner starts each episode afresh, and only then
    assert capped >= 1


@pytest.mark.slow
def test_behaviour_cloning_moves_the_actor_to_the_teacher_and_is_deterministic():
    make = partial(PadaiEnv, OVERTAKE)
    cfg = PretrainConfig(episodes=2, epochs=25, minibatch=8)
    demos = collect(make, cfg, seed=3, gamma=0.99)
    assert len(demos.actions) == len(demos.returns) == len(demos.obs['vectors']) > 10
    assert demos.successes <= demos.episodes == 2
    shapes = {k: s.shape for k, s in PadaiEnv(OVERTAKE).observation_space.spaces.items()}
    obs = obs_to_torch(demos.obs)
    target = torch.as_tensor(demos.actions).clamp(-0.97, 0.97)

    def mse(agent) -> float:
        with torch.no_grad():
            return float(((agent(obs)[0] - target) ** 2).sum(-1).mean())

    def fitted() -> tuple[torch.nn.Module, float, float]:
        torch.manual_seed(0)
        agent = build_actor_critic(shapes, 2, PolicyConfig(width=16, head_hidden=16))
        before = mse(agent)
        behaviour_clone(agent, demos, cfg, seed=5)
        return agent, before, mse(agent)

    agent, before, after = fitted()
    assert after < 0.5 * before
    assert torch.allclose(agent.action_logstd, torch.full((2,), cfg.logstd))
    again, _, _ = fitted()
    for a, b in zip(agent.state_dict().values(), again.state_dict().values()):
        assert torch.equal(a, b)


@pytest.mark.slow
def test_train_with_a_teacher_clones_first_and_logs_it(tmp_path):
    out = tmp_path / 'kick'
    assert train_cli('--scenario', 'overtake', '--out', str(out), *TINY_RUN, '--width', '16',
                     '--teacher', 'overtake', '--teacher-episodes', '1',
                     '--teacher-epochs', '1') == 0
    settings = json.loads((out / 'config.json').read_text())
    assert settings['pretrain']['teacher'] == 'overtake'
    assert settings['pretrain']['episodes'] == 1
    with open(out / 'scalars.csv') as f:  # long format: step, wall_s, tag, value
        at_start = {row['tag']: float(row['value']) for row in csv.DictReader(f)
                    if int(row['step']) == 0}
    assert at_start['pretrain/samples'] > 0
    assert 'eval/success_rate' in at_start  # the clone is evaluated before PPO starts


def test_unknown_teacher_is_refused(tmp_path, capsys):
    assert train_cli('--scenario', 'overtake', '--out', str(tmp_path / 'x'), *TINY_RUN,
                     '--teacher', 'crossroad') == 2
    assert "teacher: unknown 'crossroad'" in capsys.readouterr().err
