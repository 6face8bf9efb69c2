"""Every planner sees only what the ego perceives; the baselines behave as designed."""

import numpy as np
import pytest

from padai.evaluation.rollout import run_episode
from padai.planners import make_planner, PLANNERS, sees_ground_truth
from padai.sim.simulator import Simulator
from padai.types import Outcome
from padai.world.scenario import load_scenario


@pytest.fixture(scope='module')
def checkpoint(tmp_path_factory):
    """Weights for the planners that need them: a freshly initialised policy, with its ONNX
    graph next to it."""
    from padai.decision.policy_io import EnvConfig
    from padai.model.checkpoint import initial_checkpoint
    from padai.model.export import export_onnx

    path = initial_checkpoint(tmp_path_factory.mktemp('policy') / 'policy.pt', EnvConfig())
    export_onnx(path, path.with_suffix('.onnx'))
    return str(path)


def hidden_agent_cases():
    """(scenario, mode with hidden agents, planner) for every planner; slow: SOAP's searches
    behind the truck, and the padai planner (its `checkpoint` is exported to ONNX first)."""
    for name, mode in (('crossroad', 'both'), ('overtake', 'early'), ('t_intersection', 'late')):
        # Every planner but the full-information reference, which is handed the ground truth
        # by construction (tests/core/test_benchmark.py proves it is the only one).
        for planner in sorted(n for n in PLANNERS if not sees_ground_truth(n)):
            slow = planner == 'padai' or (name == 'overtake' and planner.startswith('soap'))
            yield pytest.param(name, mode, planner, marks=[pytest.mark.slow] if slow else [])


@pytest.mark.parametrize('name, hidden_mode, planner', list(hidden_agent_cases()))
@pytest.mark.filterwarnings('ignore:.*trained on')
def test_no_planner_can_see_a_hidden_agent(planner, name, hidden_mode, request):
    """Two worlds, same seed, one with hidden agents: until one is observed, the planner must
    make the same plans in both."""
    sc = load_scenario(name)
    worlds = [Simulator(sc), Simulator(sc)]
    needs = planner == 'padai'  # the learned policy
    ckpt = request.getfixturevalue('checkpoint') if needs else None
    planners = [make_planner(planner, ckpt), make_planner(planner, ckpt)]
    obs = [w.reset(mode, 3) for w, mode in zip(worlds, ('none', hidden_mode))]
    assert len(worlds[1].traffic.agents) > len(worlds[0].traffic.agents)
    for p in planners:
        p.reset(sc)
    steps = 0
    while True:
        hidden_ids = {a.agent_id for a in worlds[1].traffic.agents
                      if a.agent_id > len(sc.agents)}
        if {a.agent_id for a in obs[1].agents} & hidden_ids:
            break  # a hidden agent has been seen: the worlds may now differ
        plans = [p.plan(o) for p, o in zip(planners, obs)]
        for field in ('t_s', 'x_m', 'y_m', 'yaw_rad', 'v_mps'):
            np.testing.assert_allclose(getattr(plans[0], field), getattr(plans[1], field),
                                       rtol=0, atol=1e-9)
        results = [w.step(p) for w, p in zip(worlds, plans)]
        obs = [r.observation for r in results]
        steps += 1
        if any(r.outcome is not Outcome.RUNNING for r in results):
            break
    assert steps > 5


@pytest.mark.slow
def test_rsa_never_overtakes_the_truck_behind_which_it_cannot_see():
    sim = Simulator(load_scenario('overtake'))
    for mode in ('none', 'several'):
        rec = run_episode(sim, make_planner('rsa'), mode, 1)
        assert rec.outcome is Outcome.SUCCESS
        assert max(abs(st.ego.d_m) for st in rec.steps) < 0.2
        truck_speed = sim.traffic.agents[0].desired_speed_mps
        mean = np.mean([st.ego.v_mps for st in rec.steps])
        assert mean < truck_speed + 1.5  # it follows the truck


@pytest.mark.slow
@pytest.mark.parametrize('name', ['t_intersection', 'crossroad'])
def test_rsa_slows_for_the_blind_corner_and_is_safe(name):
    sc = load_scenario(name)
    sim = Simulator(sc)
    rec = run_episode(sim, make_planner('rsa'), 'none', 0)
    assert rec.outcome is Outcome.SUCCESS
    near = [st.ego.v_mps for st in rec.steps if -20.0 < st.ego.x_m < 0.0]
    assert min(near) < 0.6 * rec.steps[0].ego.v_mps  # it slowed right down before the corner
    for mode in sc.mode_names:
        for seed in range(4):
            out = run_episode(sim, make_planner('rsa'), mode, seed).outcome
            assert out is not Outcome.COLLISION, (mode, seed)


def test_rsa_plans_are_always_accepted():
    for name in ('overtake', 't_intersection', 'crossroad'):
        sim = Simulator(load_scenario(name))
        rec = run_episode(sim, make_planner('rsa'), sim.scenario.mode_names[-1], 2)
        assert all(st.refused is None for st in rec.steps)


@pytest.mark.parametrize('name', sorted(PLANNERS))
def test_registration_says_how_the_factory_takes_a_checkpoint(name):
    """`Registered` states what `make_planner` passes; the factory's signature agrees."""
    import inspect

    planner = PLANNERS[name]
    arg = inspect.signature(planner.factory).parameters.get('checkpoint')
    assert planner.takes_checkpoint == (arg is not None)
    assert planner.needs_checkpoint == (arg is not None and arg.default is arg.empty)
    assert planner.description and planner.factory.name == name


def test_make_planner_builds_by_the_registration(monkeypatch):
    from padai.planners import ConstantSpeedPlanner, Registered

    class Optional(ConstantSpeedPlanner):
        def __init__(self, checkpoint='default.pt'):
            super().__init__()
            self.checkpoint = checkpoint

    monkeypatch.setitem(PLANNERS, 'optional', Registered(Optional, 'weights optional',
                                                         takes_checkpoint=True))
    assert make_planner('optional').checkpoint == 'default.pt'
    assert make_planner('optional', 'w.pt').checkpoint == 'w.pt'
    with pytest.raises(ValueError, match=r"unknown planner 'nope' \(known: constant_speed, "):
        make_planner('nope')
    with pytest.raises(ValueError, match="planner 'padai' needs a checkpoint"):
        make_planner('padai')
    with pytest.raises(ValueError, match="planner 'rsa' takes no checkpoint \\(got 'w.pt'\\)"):
        make_planner('rsa', 'w.pt')
    with pytest.raises(ValueError, match='must take one'):
        Registered(Optional, 'inconsistent', needs_checkpoint=True)
