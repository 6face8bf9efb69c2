"""Benchmark v2 (the shipped scenario files; benchmark v1 is kept under `scenarios/v1/`):
hidden agents timed at a trigger against the ego's actual motion, scripted (non-reactive)
actors, and the full-information reference planner `oracle_emp`, the one planner that sees
hidden agents."""

import numpy as np
import pytest

from padai.config import ConfigError
from padai.evaluation.rollout import run_episode
from padai.planners import make_planner, PLANNERS
from padai.planners.oracle import GroundTruthPlanner, OracleEmPlanner
from padai.sim.simulator import Simulator
from padai.types import GroundTruth, Observation, Outcome
from padai.world.scenario import load_scenario, SCENARIO_DIR

V2 = ('overtake', 't_intersection', 'crossroad')
HIDDEN_MODES = {'overtake': ('early', 'late', 'several'),
                't_intersection': ('early', 'late', 'yielding'),
                'crossroad': ('left', 'right', 'both')}


def _first_seen(rec, agent_id: int) -> float | None:
    for st in rec.steps:
        seen = dict(zip(st.agent_ids.tolist(), st.observed.tolist()))
        if seen.get(agent_id):
            return st.t_s
    return None


@pytest.mark.parametrize('name', V2)
def test_v2_files_load_with_trigger_timing_and_scripted_actors(name):
    sc = load_scenario(name)
    assert sc.timing == 'trigger'
    for mode in HIDDEN_MODES[name]:
        for a in sc.modes[mode].agents:
            assert a.arrival.trigger_within_m is not None
            assert a.reactive == a.yielding  # only the yielding driver looks at the ego
    assert load_scenario(f'v1/{name}').timing == 'reset'  # benchmark v1, for its results


@pytest.mark.parametrize('name', V2)
def test_a_hidden_agent_exists_only_from_its_trigger_and_is_hidden_then(name):
    """Before its trigger an agent is nowhere (so never seen); at its trigger it starts out
    of the ego's view, and the ego was within the drawn distance of the meeting place."""
    sim = Simulator(load_scenario(name))
    fired = 0
    for mode in HIDDEN_MODES[name]:
        for seed in range(1000, 1006):
            rec = run_episode(sim, make_planner('constant_speed'), mode, seed)
            by_id = {ag.agent_id: ag for ag in sim.traffic.agents}
            for tr in rec.triggers:
                fired += 1
                for st in rec.steps:
                    if st.t_s < tr.t_s - 1e-9:
                        assert tr.agent_id not in st.agent_ids.tolist()
                step = next(st for st in rec.steps if abs(st.t_s - tr.t_s) < 1e-9)
                present = tr.agent_id in step.agent_ids.tolist()
                if present:
                    i = step.agent_ids.tolist().index(tr.agent_id)
                    assert not step.observed[i], f'{mode} {seed}: seen at its trigger'
                assert by_id[tr.agent_id].trigger is None
    assert fired > 0


def test_the_trigger_times_the_agent_against_the_egos_current_speed():
    """A scripted car alone on its route reaches the meeting place `offset_s` after the ego
    would have at the speed it had at the trigger (to a step)."""
    sc = load_scenario('crossroad')
    sim = Simulator(sc)
    checked = 0
    for seed in range(1000, 1010):
        rec = run_episode(sim, make_planner('constant_speed'), 'left', seed)
        (tr,) = rec.triggers
        if tr.untimed:
            continue
        agent = next(ag for ag in sim.traffic.agents if ag.agent_id == tr.agent_id)
        step = next(st for st in rec.steps if abs(st.t_s - tr.t_s) < 1e-9)
        # Re-derive the timing from the spec's draws: the constant-speed ego keeps its speed.
        crossing_ego_s = agent.ego_conflict_s_m
        want = tr.t_s + (crossing_ego_s - step.ego.s_m) / step.ego.v_mps
        # When the car's centre reached the crossing of the routes (its own arc length).
        t_at = None
        for st in rec.steps:
            ids = st.agent_ids.tolist()
            if tr.agent_id in ids:
                x, y = st.agent_states[ids.index(tr.agent_id), :2]
                s, _ = agent.route.project(np.array([[x, y]]))
                if s[0] >= agent.conflict_s_m:
                    t_at = st.t_s
                    break
        if t_at is None or rec.outcome is Outcome.COLLISION:
            continue  # the episode ended first
        offset = t_at - want
        lo, hi = sc.modes['left'].agents[0].arrival.offset_s
        assert lo - 0.15 <= offset <= hi + 0.15, (seed, offset)
        checked += 1
    assert checked >= 3


@pytest.mark.parametrize('name', V2)
def test_v2_episodes_are_reproducible_from_their_seed(name):
    sim = Simulator(load_scenario(name))
    mode = HIDDEN_MODES[name][-1]
    a = run_episode(sim, make_planner('constant_speed'), mode, 1003)
    b = run_episode(sim, make_planner('constant_speed'), mode, 1003)
    assert a.triggers == b.triggers and a.outcome == b.outcome
    assert len(a.steps) == len(b.steps)
    for x, y in zip(a.steps, b.steps):
        assert x.ego == y.ego
        np.testing.assert_array_equal(x.agent_states, y.agent_states)


def test_untimed_starts_are_rare():
    """Where an agent's timed start is in view it starts later, hidden (`untimed`); over the
    hidden-agent modes that happens in under 10 % of the episodes."""
    untimed = total = 0
    for name in V2:
        sim = Simulator(load_scenario(name))
        for mode in HIDDEN_MODES[name]:
            for seed in range(1000, 1008):
                rec = run_episode(sim, make_planner('constant_speed'), mode, seed)
                untimed += any(t.untimed for t in rec.triggers)
                total += 1
    assert untimed / total < 0.1, f'{untimed} of {total}'


def test_a_scripted_actor_never_brakes_for_the_ego():
    """The crossing cars keep their speed profile with the constant-speed ego driving
    into their path (a straight route: their speed never falls); a reactive driver brakes."""
    sim = Simulator(load_scenario('crossroad'))
    braked = []
    for seed in range(1000, 1006):
        obs = sim.reset('left', seed)
        ego = make_planner('constant_speed')
        ego.reset(sim.scenario)
        speeds = []
        while True:
            res = sim.step(ego.plan(obs))
            obs = res.observation
            speeds += [ag.v_mps for ag in sim.traffic.active() if ag.spec.name == 'from_left']
            if res.outcome is not Outcome.RUNNING:
                break
        braked.append(len(speeds) > 1 and min(np.diff(speeds)) < -1e-9)
    assert not any(braked)


# -- the full-information reference ---------------------------------------------------------
def test_only_the_oracle_plans_from_ground_truth_by_construction():
    oracles = {n for n, r in PLANNERS.items() if issubclass(r.factory, GroundTruthPlanner)}
    assert oracles == {'oracle_emp'}
    oracle = make_planner('oracle_emp')
    sim = Simulator(load_scenario('crossroad'))
    obs = sim.reset('left', 1000)
    with pytest.raises(TypeError, match='ground truth'):
        oracle.plan(obs)  # an observation is not its input

    class Spy:
        name = 'spy'

        def __init__(self):
            self.inputs = []

        def reset(self, scenario):
            pass

        def plan(self, observation):
            self.inputs.append(type(observation))
            return make_planner('constant_speed').plan(observation)

    spy = Spy()
    run_episode(sim, spy, 'left', 1000, until_s=2.0)
    assert set(spy.inputs) == {Observation}  # a planner is never handed GroundTruth


def test_ground_truth_holds_the_hidden_agents_that_the_observation_lacks():
    sim = Simulator(load_scenario('crossroad'))
    obs = sim.reset('left', 1000)
    while not sim.traffic.active():
        obs = sim.step(make_planner('constant_speed').plan(obs)).observation
    truth = sim.ground_truth(obs)
    assert isinstance(truth, GroundTruth) and truth.perceived is obs
    assert {a.agent_id for a in truth.world.agents} == {
        ag.agent_id for ag in sim.traffic.active()}
    assert not obs.agents  # hidden from the ego


@pytest.mark.slow
def test_the_oracle_solves_what_emp_collides_in():
    """Same crossroad episodes: EMP (what the ego sees) collides, the oracle (the ground
    truth) not."""
    name = 'crossroad'
    sim = Simulator(load_scenario(name))
    emp_hits = 0
    for mode in HIDDEN_MODES[name][:2]:
        for seed in range(1000, 1005):
            emp_hits += run_episode(sim, make_planner('emp'), mode, seed).outcome is \
                Outcome.COLLISION
            assert run_episode(sim, OracleEmPlanner(), mode, seed).outcome is Outcome.SUCCESS
    assert emp_hits >= 2


# -- the new keys ----------------------------------------------------------------------------
def _write(tmp_path, text: str):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    return path


@pytest.mark.parametrize('edit, message', [
    (('timing: trigger', 'timing: sometimes'), 'timing: expected one of reset, trigger'),
    (('trigger_within_m: [25.0, 40.0]}', 'trigger_within_m: [40.0, 25.0]}'),
     'trigger_within_m'),
    (('reactive: false', 'reactive: 3'), 'reactive: expected true or false'),
    (('timing: trigger', 'timing: reset'), 'expected none with timing: reset'),
])
def test_bad_v2_keys_name_the_file_and_key(tmp_path, edit, message):
    text = (SCENARIO_DIR / 'crossroad.yaml').read_text()
    assert edit[0] in text
    path = _write(tmp_path, text.replace(edit[0], edit[1], 1))
    with pytest.raises(ConfigError, match=message) as err:
        load_scenario(path)
    assert str(path) in str(err.value) and '\n' not in str(err.value)


def test_a_missing_trigger_under_trigger_timing_is_refused(tmp_path):
    text = (SCENARIO_DIR / 'crossroad.yaml').read_text()
    text = text.replace(', trigger_within_m: [25.0, 40.0]}', '}')
    with pytest.raises(ConfigError, match='trigger_within_m: missing'):
        load_scenario(_write(tmp_path, text))


def test_the_old_timing_still_reproduces_its_recorded_results():
    """Benchmark v1 (`timing: reset`, scenarios/v1/) stays selectable: a recorded v1
    evaluation comes out the same, episode by episode."""
    from pathlib import Path

    from padai.evaluation.reproduce import reproduce

    results = Path(__file__).resolve().parents[2] / 'results'
    path = results / 'v1/baselines/crossroad-constant_speed.json'
    c = reproduce(path)
    assert c.episodes == 100 and not c.differences, c.differences[:5]


def test_v2_results_count_untimed_episodes_and_v1_results_do_not():
    from padai.evaluation.evaluate import EvalConfig, evaluate

    v2 = evaluate(EvalConfig('crossroad', 'constant_speed', episodes=4, seed=1000))
    assert all(isinstance(run['untimed'], bool) for run in v2['runs'])
    assert v2['untimed_share'] == sum(run['untimed'] for run in v2['runs']) / 4
    v1 = evaluate(EvalConfig('v1/crossroad', 'constant_speed', episodes=2, seed=1000))
    assert 'untimed_share' not in v1 and all('untimed' not in run for run in v1['runs'])


def test_the_report_gives_speeds_as_a_fraction_of_the_oracles():
    from pathlib import Path

    from padai.tools.report import oracle_fractions

    cells = {('emp', 'crossroad'): (Path('a'), {'mean_speed_mps': 6.0}),
             ('oracle_emp', 'crossroad'): (Path('b'), {'mean_speed_mps': 12.0}),
             ('rsa', 'crossroad'): (Path('c'), {'mean_speed_mps': None})}
    lines = oracle_fractions(cells, ['crossroad'])
    assert '| emp | 0.50 |' in lines and '| oracle_emp | 1.00 |' in lines
    assert '| rsa | - |' in lines
    assert oracle_fractions({k: v for k, v in cells.items() if k[0] != 'oracle_emp'},
                            ['crossroad']) == []


def test_the_trigger_figure_is_of_a_collision_with_an_agent_that_started_hidden(tmp_path):
    """`padai report --trigger-figures`: the recorded T-intersection EMP run's first such
    collision is re-run and drawn (its agent was timed at its trigger, not untimed)."""
    from pathlib import Path

    from padai.evaluation.evaluate import load_results
    from padai.tools.report import make_report, trigger_collision

    path = Path(__file__).resolve().parents[2] / 'results/baselines/t_intersection-emp.json'
    run, _, record, tr = trigger_collision(load_results(path))
    assert run['outcome'] == 'collision' and record.outcome is Outcome.COLLISION
    assert record.reason == f'collision with agent {tr.agent_id}' and not tr.untimed
    written = make_report([path], tmp_path, figures=0, trigger_figures=True)
    assert [p.name for p in written if p.suffix == '.png'] == [
        f'trigger_emp_t_intersection_{run["index"]:03d}_{run["mode"]}_seed{run["seed"]}.png']
