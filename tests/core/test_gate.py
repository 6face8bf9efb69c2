"""The safety gate: any planner's plans through the safety interaction mechanism."""

import json
from dataclasses import replace

import numpy as np
import pytest

from padai.decision.gate import first_contact_s, SafetyGate
from padai.decision.polynomial import evaluate as evaluate_poly, quintic
from padai.decision.safety import proper_response
from padai.decision.trajectory import Trajectory
from padai.evaluation.evaluate import build_planner, EvalConfig, evaluate, load_results
from padai.evaluation.reproduce import recorded_config
from padai.evaluation.rollout import run_episode
from padai.planners import make_planner
from padai.planners.gated import GatedPlanner
from padai.prediction.predictor import ConstantVelocityPredictor, Prediction
from padai.sim.simulator import Simulator
from padai.types import ObservedAgent, Outcome
from padai.world.scenario import load_scenario


def gated_episode(name, mode, seed, planner='constant_speed'):
    """One episode of `planner` behind the gate: the simulator, the gated planner, and the
    plans the inner planner made, step by step."""
    sc = load_scenario(name)
    sim = Simulator(sc)
    gated = build_planner(planner, gate=True)
    gated.reset(sc)
    obs = sim.reset(mode, seed)
    followed, observations = [], []
    while True:
        observations.append(obs)
        followed.append(gated.plan(obs))
        res = sim.step(followed[-1])
        obs = res.observation
        if res.outcome is not Outcome.RUNNING:
            return sim, gated, followed, observations


def test_an_emerging_agent_is_met_by_the_proper_response():
    """The T-intersection's early car emerges in front of the constant-speed ego: the gate's
    first replacement names it and the crossing rule, the ego brakes, and the episode the
    blind ego loses (a collision) ends without one."""
    sim, gated, followed, observations = gated_episode('t_intersection', 'early', 2001)
    hidden = max(a.agent_id for a in sim.traffic.agents)
    k = next(i for i, v in enumerate(gated.verdicts) if not v.passed)
    first = gated.verdicts[k]
    assert first.checked and first.safety.agent_id == hidden
    assert first.safety.rule == 'crossing_conflict' and first.reason.startswith('RSS')
    assert all(v.passed for v in gated.verdicts[:k])
    steps = sim.record.steps
    assert steps[k + 5].ego.v_mps < steps[k].ego.v_mps - 1.0  # it brakes
    assert sim.outcome is Outcome.SUCCESS
    blind = Simulator(sim.scenario)
    assert run_episode(blind, make_planner('constant_speed'), 'early', 2001).outcome is \
        Outcome.COLLISION


def test_the_gate_never_passes_a_plan_it_did_not_find_safe():
    """Every plan passed on at a step was RSS-safe at that step (a fresh check with the same
    predictor agrees), or is a last resort named as such; every other step follows the proper
    response."""
    sim, gated, followed, observations = gated_episode('crossroad', 'both', 2003)
    check = gated.gate.mechanism.check
    ego = sim.scenario.ego
    assert not all(v.passed for v in gated.verdicts)
    for obs, traj, v in zip(observations, followed, gated.verdicts):
        if v.passed:
            assert v.checked
            safe = check(traj, obs, ego.length_m, ego.width_m).safe
            assert safe or 'braking cannot restore it' in v.reason
        else:
            assert v.reason and np.all(np.diff(traj.v_mps) <= 1e-9)  # braking only


def _start(name='crossroad', mode='none', seed=0):
    sc = load_scenario(name)
    sim = Simulator(sc)
    obs = sim.reset(mode, seed)
    gate = SafetyGate(ConstantVelocityPredictor())
    gate.reset(sc)
    return sc, sim, obs, gate


def test_no_plan_a_malformed_plan_and_a_refused_plan_are_replaced_with_the_reason():
    sc, sim, obs, gate = _start()
    planner = make_planner('constant_speed')
    planner.reset(sc)
    plan = planner.plan(obs)
    out = gate.step(obs, plan)
    assert out.verdict.passed and out.trajectory is plan and out.verdict.reason == ''
    out = gate.step(obs, None, 'stale: 0.500 s old')
    assert not out.verdict.passed and out.verdict.reason == 'stale: 0.500 s old'
    assert not out.verdict.checked and out.verdict.replaced_since_s == obs.t_s
    teleport = replace(plan, x_m=plan.x_m + np.where(np.arange(len(plan)) > 0, 30.0, 0.0))
    out = gate.step(obs, teleport)
    assert not out.verdict.passed and out.verdict.reason.startswith('malformed plan: ')
    assert out.trajectory is not teleport
    # The refused plan again (an outside planner that has not replanned) stays refused.
    out = gate.step(obs, teleport)
    assert not out.verdict.passed and out.verdict.reason.startswith('held')
    # A new plan that passes ends the replacement.
    out = gate.step(obs, planner.plan(obs))
    assert out.verdict.passed and out.verdict.replaced_since_s is None
    assert gate.replacement is None


def test_the_held_replacement_is_rebuilt_only_when_it_runs_out():
    sc, sim, obs, gate = _start()
    first = gate.step(obs, None).trajectory
    held = [first]
    for _ in range(40):  # 4 s of no plan: the 3 s proper response runs out once
        obs = sim.step(held[-1]).observation
        held.append(gate.step(obs, None).trajectory)
    rebuilt = [k for k in range(1, len(held)) if held[k] is not held[k - 1]]
    assert len(rebuilt) == 1 and held[rebuilt[0]].t_s[-1] > first.t_s[-1]
    assert sim.ego.v_mps == 0.0 and not sim.record.steps[-1].refused


def test_an_agent_inside_the_stopping_distance_brings_emergency_braking():
    """An agent the RSS proper response (b_min) cannot keep clear of: the replacement brakes at
    the ego's limit and says so."""
    sim, gated, followed, observations = gated_episode('t_intersection', 'late', 2002)
    hard = [k for k, v in enumerate(gated.verdicts) if 'emergency braking' in v.reason]
    assert hard
    k = hard[0]
    assert followed[k].a_mps2[0] == -sim.scenario.ego.limits.brake_max_mps2


def test_the_last_resort_keeps_a_plan_that_escapes_what_braking_cannot():
    """A car head-on in the ego's lane, too close to stop for: braking touches it, a plan that
    swerves to the free lane does not, so the plan is kept (and the reason says why)."""
    sc, sim, obs, gate = _start('overtake', 'none', 0)
    ego, path = obs.ego, obs.road.route_path
    tau = np.arange(0.0, 3.05, 0.1)
    lateral = quintic(0.0, 0.0, 0.0, 3.5, 0.0, 0.0, 1.5)
    tl = np.minimum(tau, 1.5)
    d = evaluate_poly(lateral, tl)
    d_rate = np.where(tau < 1.5, evaluate_poly(lateral, tl, 1), 0.0)
    s = ego.s_m + ego.v_mps * tau
    xy = path.position(s, d)
    plan = Trajectory(obs.t_s + tau, xy[:, 0], xy[:, 1],
                      path.heading(s) + np.arctan2(d_rate, ego.v_mps),
                      np.full_like(tau, ego.v_mps), np.zeros_like(tau))
    assert gate.problem(plan, obs) is None
    cx, cy = path.position(np.array([ego.s_m + 40.0]), np.array([0.0]))[0]
    heading = float(path.heading(ego.s_m + 40.0)) + np.pi
    t = np.arange(0.0, 1.05, 0.1)
    car = Prediction(99, obs.t_s + t, cx + 15.0 * t * np.cos(heading),
                     cy + 15.0 * t * np.sin(heading), np.full(11, heading), np.full(11, 15.0),
                     4.8, 1.9)

    class Fixed:
        name = 'fixed'

        def predict(self, agents, now_s, horizon_s, dt_s, observation=None):
            return [car]

    obs = replace(obs, agents=(ObservedAgent(99, 'car', cx, cy, heading, 15.0, 0.0, 4.8, 1.9,
                                             np.zeros((1, 5)), 0.0),))
    gate.mechanism.predictor = Fixed()
    brake = proper_response(obs, sc.ego.limits.brake_max_mps2)
    length, width = sc.ego.length_m, sc.ego.width_m
    assert first_contact_s(brake, [car], obs.t_s, 3.0, 0.1, length, width) < 3.0
    assert first_contact_s(plan, [car], obs.t_s, 3.0, 0.1, length, width) == np.inf
    out = gate.step(obs, plan)
    assert out.verdict.passed and out.trajectory is plan and not out.verdict.safety.safe
    assert 'braking cannot restore it' in out.verdict.reason
    # Without the escape (the plan drives on in lane) the gate brakes as hard as it can.
    straight = replace(plan, x_m=path.position(s, 0.0 * s)[:, 0],
                       y_m=path.position(s, 0.0 * s)[:, 1], yaw_rad=path.heading(s))
    out = gate.step(obs, straight)
    assert not out.verdict.passed and 'emergency braking' in out.verdict.reason


def test_gated_evaluation_is_deterministic_and_records_the_gate(tmp_path):
    config = EvalConfig('t_intersection', 'constant_speed', episodes=4, seed=2000, gate=True)
    a, b = evaluate(config), evaluate(replace(config, workers=2))
    assert a['gate'] is True and a['runs'] == b['runs']
    assert all(set(r['gate']) == {'replaced_steps', 'replacements'} for r in a['runs'])
    stats = a['gate_stats']
    assert 0.0 < stats['replaced_share'] < 1.0 and stats['episodes_replaced'] > 0.0
    path = tmp_path / 'gated.json'
    path.write_text(json.dumps(a))
    assert recorded_config(load_results(path)).gate is True
    raw = evaluate(replace(config, gate=False))
    assert 'gate_stats' not in raw and raw['gate'] is False
    assert all('gate' not in r for r in raw['runs'])


def test_gated_planner_summary_marks_the_replaced_steps():
    sim, gated, followed, observations = gated_episode('t_intersection', 'early', 2001)
    assert isinstance(gated, GatedPlanner) and gated.name == 'constant_speed'
    s = gated.summary(followed[-1])
    assert s.safe is True and not s.risky
    k = next(i for i, v in enumerate(gated.verdicts) if not v.passed)
    gated.verdicts = gated.verdicts[:k + 1]
    s = gated.summary(followed[k])
    assert s.safe is False and s.risky and s.trigger.startswith('gate: RSS')


@pytest.mark.parametrize('mode, seed', [('none', 2000), ('left', 2001)])
def test_the_constant_speed_planner_is_unchanged_while_nothing_slows_it(mode, seed):
    """Its resuming ramp (after a gate's replacement) never runs in its own episodes."""
    sc = load_scenario('crossroad')
    sim = Simulator(sc)
    planner = make_planner('constant_speed')
    planner.reset(sc)
    obs = sim.reset(mode, seed)
    for _ in range(30):
        traj = planner.plan(obs)
        assert np.all(traj.v_mps == planner.speed) and np.all(traj.a_mps2 == 0.0)
        obs = sim.step(traj).observation


def test_report_rows_gated_results_apart_with_the_gate_table(tmp_path, capsys):
    """`padai report` keeps a gated planner's results in a row of its own, adds the gate's
    table, draws gated episodes through the gate, and skips figures of an outside planner."""
    from padai.evaluation.evaluate import write_results
    from padai.tools.cli import main

    raw = write_results(evaluate(EvalConfig('t_intersection', 'constant_speed', episodes=2,
                                            seed=2001)), tmp_path / 'raw.json')
    gated = evaluate(EvalConfig('t_intersection', 'constant_speed', episodes=2, seed=2001,
                                gate=True))
    gated_path = write_results(gated, tmp_path / 'gated.json')
    outside = write_results(dict(gated, planner='lane_follower'), tmp_path / 'outside.json')
    out = tmp_path / 'report'
    assert main(['report', str(raw), str(gated_path), str(outside), '-o', str(out),
                 '--runs', '1']) == 0
    md = (out / 'table.md').read_text()
    rows = [line.split(' | ')[0] for line in md.splitlines()[2:5]]
    assert rows == ['| constant_speed', '| constant_speed + gate', '| lane_follower + gate']
    g = gated['gate_stats']
    assert (f'| constant_speed + gate | {100 * g["replaced_share"]:.1f} % / '
            f'{g["replacements_per_episode"]:.1f} / ') in md
    assert '| lane_follower + gate |' in md
    pngs = sorted(p.name for p in (out / 'figures').glob('*.png'))
    assert [p.rsplit('_', 1)[0] for p in pngs] == [
        'constant_speed_gated_t_intersection_001_early_seed2002',
        'constant_speed_t_intersection_001_early_seed2002']
    assert 'lane_follower is no registered planner' in capsys.readouterr().err


def test_every_replacement_is_one_the_ego_may_follow():
    """EMP's overtake behind the gate (seed 2000, `several`; seed 2003 until the proper
    response's lane return changed that episode): the proper response's settling lateral
    motion at a crawl exceeds the curvature limit there, so the gate brakes in lane instead;
    the simulator refuses none of what the gate passes on."""
    sim, gated, followed, observations = gated_episode('overtake', 'several', 2000, 'emp')
    gate = gated.gate
    replaced = [k for k, v in enumerate(gated.verdicts) if not v.passed]
    assert replaced and not any(st.refused for st in sim.record.steps)
    in_lane = [k for k in replaced if gate.problem(
        proper_response(observations[k], gate.decel_mps2), observations[k]) is not None]
    assert in_lane  # the case this covers happened
