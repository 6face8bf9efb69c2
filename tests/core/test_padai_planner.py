"""The Pad-AI planner runs the environment's decision loop: the same observations at every
decision, the same episodes as PadaiEnv with the same policy (through `padai eval`), the
mechanism's switch to the proper response between decisions, and its backends and predictors."""

import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch
from policy_checkpoints import briefly_trained, env_episode, reference_env

from padai.decision.primitives import EndConditions
from padai.evaluation.evaluate import episode_jobs, EvalConfig, evaluate
from padai.model import export as policy_export
from padai.model.export import file_sha256, SHA_KEY
from padai.planners import make_planner, PadaiPlanner, PLANNERS
from padai.prediction.predictor import ConstantVelocityPredictor
from padai.sim.simulator import Simulator
from padai.tools.cli import main
from padai.types import Outcome
from padai.world.scenario import load_scenario

SCENARIO = 't_intersection'


@pytest.fixture(scope='module')
def checkpoint(tmp_path_factory):
    """A briefly trained policy (t_exec 0.5 s) with its ONNX graph next to it."""
    path = briefly_trained(tmp_path_factory.mktemp('padai'), SCENARIO, t_exec_s=0.5)
    assert main(['export', '--checkpoint', str(path)]) == 0
    assert path.with_suffix('.onnx').exists()
    return path


@pytest.fixture(scope='module')
def reference(checkpoint):
    """PadaiEnv episodes of the policy on the first eight evaluation jobs (two per mode)."""
    env, agent, normalizer = reference_env(checkpoint)
    jobs = episode_jobs(load_scenario(SCENARIO).mode_names, 8, 0)
    return jobs, [env_episode(env, agent, normalizer, mode, seed) for _, mode, seed in jobs]


# Slow: nearly every test needs `checkpoint`, a PPO update and an ONNX export (about 10 s).
pytestmark = [pytest.mark.usefixtures('one_thread'), pytest.mark.slow]


def planner_episode(planner, mode, seed):
    """The harness's loop (rollout.run_episode), keeping the planner's observation and action
    of every decision."""
    sim = Simulator(load_scenario(SCENARIO))
    planner.reset(sim.scenario)
    obs = sim.reset(mode, seed)
    seen, actions, recheck_switches = [], [], []
    while True:
        before = len(planner.decisions)
        was_risky = planner.runner is not None and planner.runner.risky
        traj = planner.plan(obs)
        if len(planner.decisions) > before:
            seen.append(planner.last_input)
            actions.append(planner.decisions[-1].action)
        elif planner.runner.risky and not was_risky:
            recheck_switches.append(obs.t_s)
        res = sim.step(traj)
        obs = res.observation
        if res.outcome is not Outcome.RUNNING:
            break
    steps = sim.record.steps
    return {'outcome': res.outcome.name.lower(), 'steps': len(steps) - 1,
            'mean_speed_mps': sum(st.ego.v_mps for st in steps) / len(steps),
            'observations': seen, 'actions': actions, 'switches': recheck_switches}


def test_registered_and_needs_a_checkpoint():
    assert PLANNERS['padai'].factory is PadaiPlanner and PLANNERS['padai'].needs_checkpoint
    with pytest.raises(ValueError, match='needs a checkpoint'):
        make_planner('padai')
    with pytest.raises(ValueError, match='no such checkpoint'):
        make_planner('padai', 'missing.pt')


def test_observations_and_actions_equal_the_environments(checkpoint, reference):
    jobs, env_runs = reference
    planner = PadaiPlanner(str(checkpoint), backend='torch')
    switches = 0
    for (_, mode, seed), ref in zip(jobs, env_runs):
        run = planner_episode(planner, mode, seed)
        assert run['outcome'] == ref['outcome'] and run['steps'] == ref['steps']
        assert run['mean_speed_mps'] == ref['mean_speed_mps']
        assert len(run['observations']) == len(ref['observations'])
        for mine, theirs in zip(run['observations'], ref['observations']):
            assert mine.keys() == theirs.keys()
            for key in mine:
                np.testing.assert_array_equal(mine[key], theirs[key], err_msg=key)
        np.testing.assert_array_equal(np.array(run['actions']),
                                      np.array(ref['actions'], dtype=np.float64))
        switches += len(run['switches'])
    # The policy's episodes exercise the mechanism between decisions, not only at them.
    assert switches > 0


def test_padai_eval_gives_the_environments_episodes(checkpoint, reference):
    jobs, env_runs = reference
    results = evaluate(EvalConfig(SCENARIO, 'padai', str(checkpoint), episodes=len(jobs)))
    assert results['checkpoint'] == str(checkpoint)
    outcomes = {r['outcome'] for r in env_runs}
    assert len(outcomes) >= 2, f'only {outcomes}: a weak test'
    for run, ref in zip(results['runs'], env_runs):
        assert (run['outcome'], run['steps']) == (ref['outcome'], ref['steps'])
        assert run['mean_speed_mps'] == pytest.approx(ref['mean_speed_mps'], abs=1e-4)
        assert run['refused_steps'] == 0  # every primitive and response is followable


def test_onnx_and_torch_backends_decide_alike(checkpoint):
    onnx_planner = PadaiPlanner(str(checkpoint))
    torch_planner = PadaiPlanner(str(checkpoint), backend='torch')
    assert onnx_planner.backend == 'onnx' and torch_planner.backend == 'torch'
    a = planner_episode(onnx_planner, 'late', 3)
    b = planner_episode(torch_planner, 'late', 3)
    assert a['outcome'] == b['outcome']
    n = min(len(a['actions']), len(b['actions']))
    np.testing.assert_allclose(a['actions'][:n], b['actions'][:n], atol=1e-5)


def test_propose_before_plan_gives_the_same_episode(checkpoint):
    """What a ROS node does while the predictions are on their way (`propose`, then `plan` on
    the same observation) drives the episode exactly as `plan` alone, and the policy is called
    once per decision (the proposal is used, not recomputed)."""
    plain = PadaiPlanner(str(checkpoint))
    ref = planner_episode(plain, 'late', 3)
    split = PadaiPlanner(str(checkpoint))
    calls = []
    policy = split.policy
    split.policy = lambda x: calls.append(1) or policy(x)
    plan = split.plan

    def propose_then_plan(obs):
        split.propose(obs)
        split.propose(obs)  # twice: a repeated message must not shift the history
        return plan(obs)
    split.plan = propose_then_plan
    run = planner_episode(split, 'late', 3)
    assert (run['outcome'], run['steps']) == (ref['outcome'], ref['steps'])
    assert run['mean_speed_mps'] == ref['mean_speed_mps']
    np.testing.assert_array_equal(np.array(run['actions']), np.array(ref['actions']))
    assert len(calls) == 2 * len(split.decisions) > 0  # one call per propose at a decision


def test_decision_every_t_exec_and_proper_response_until_the_next(checkpoint):
    planner = PadaiPlanner(str(checkpoint), backend='torch')
    sim = Simulator(load_scenario(SCENARIO))
    planner.reset(sim.scenario)
    obs = sim.reset('none', 0)
    for _ in range(21):
        traj = planner.plan(obs)
        assert traj.t_s[0] <= obs.t_s + 1e-9  # never a plan that starts in the future
        obs = sim.step(traj).observation
    # t_exec 0.5 s: decisions at 0, 0.5, 1.0, 1.5 and 2.0 s.
    assert [d.t_s for d in planner.decisions] == pytest.approx([0.0, 0.5, 1.0, 1.5, 2.0])
    for d in planner.decisions:
        assert -1.0 < d.action.min() and d.action.max() < 1.0
        assert 0.0 <= d.v_target_mps <= 13.9 and d.compute_s >= d.policy_s > 0.0


def test_infeasible_primitive_becomes_the_proper_response(checkpoint, monkeypatch):
    planner = PadaiPlanner(str(checkpoint), backend='torch')
    sim = Simulator(load_scenario(SCENARIO))
    planner.reset(sim.scenario)
    # A policy that asks for 40 m/s in 3 s from about 10 m/s: beyond the acceleration limit.
    monkeypatch.setattr(planner, 'policy', lambda obs: (np.array([[1.0, 0.0]]), np.zeros(1)))
    planner._end = EndConditions((0.0, 40.0), (0.0, 0.0))
    obs = sim.reset('none', 0)
    v0 = obs.ego.v_mps
    traj = planner.plan(obs)
    decision = planner.decisions[-1]
    assert decision.v_target_mps == 40.0
    assert 'acceleration' in decision.infeasible and not decision.safe
    assert planner.runner.risky and planner.runner.reason == decision.infeasible
    # The proper response brakes at the RSS minimum braking deceleration.
    brake = planner.mechanism.params.brake_min_mps2
    assert traj.v_mps[10] == pytest.approx(max(v0 - brake * 1.0, 0.0), abs=1e-6)
    assert planner.plan(sim.step(traj).observation) is traj  # until the next decision


def test_predictor_choice(checkpoint, tmp_path):
    assert isinstance(PadaiPlanner(str(checkpoint), backend='torch').predictor,
                      ConstantVelocityPredictor)
    with pytest.raises(ValueError, match='predictor'):
        PadaiPlanner(str(checkpoint), predictor=str(tmp_path / 'none.pt'), backend='torch')
    with warnings.catch_warnings(record=True):
        warnings.simplefilter('always')
        planner = PadaiPlanner(str(checkpoint), predictor='learned', backend='torch')
    assert planner.mechanism.predictor is planner.predictor


def test_missing_or_stale_onnx_is_exported_on_the_fly(checkpoint, tmp_path, monkeypatch):
    ckpt = tmp_path / 'copy.pt'
    ckpt.write_bytes(checkpoint.read_bytes())
    with pytest.warns(UserWarning, match='no .*copy.onnx'):
        planner = PadaiPlanner(str(ckpt))
    assert planner.backend == 'onnx'
    assert planner.policy.metadata[SHA_KEY] == file_sha256(ckpt)
    assert not ckpt.with_suffix('.onnx').exists()  # exported into a temporary folder
    # A graph lying next to a checkpoint that was since overwritten is stale: re-exported.
    ckpt.with_suffix('.onnx').write_bytes(checkpoint.with_suffix('.onnx').read_bytes())
    retrained = torch.load(ckpt, weights_only=True)
    retrained['global_step'] = 128
    torch.save(retrained, ckpt)
    exported = []

    def fake_export(src, out):  # the real export takes seconds; its result is tested above
        exported.append(src)
        return Path(shutil.copy(checkpoint.with_suffix('.onnx'), out))

    monkeypatch.setattr(policy_export, 'export_onnx', fake_export)
    with pytest.warns(UserWarning, match='stale'):
        assert PadaiPlanner(str(ckpt)).backend == 'onnx'
    assert exported == [ckpt]


def test_without_onnxruntime_it_falls_back_to_torch(checkpoint, monkeypatch):
    import sys
    monkeypatch.setitem(sys.modules, 'onnxruntime', None)  # import fails
    with pytest.warns(UserWarning, match='running the policy in torch'):
        planner = PadaiPlanner(str(checkpoint))
    assert planner.backend == 'torch'


def test_a_fresh_onnx_graph_starts_the_planner_without_torch():
    """A shipped policy (its graph exported from that very checkpoint, with the env settings
    and observation shapes in its metadata) starts the planner without importing torch, which
    took about 2 s of a planner node's start-up; the decisions are the graph's either way."""
    import subprocess
    import sys

    code = ('import sys\n'
            'from padai.planners import make_planner\n'
            "p = make_planner('padai', 'models/t_intersection/policy.pt')\n"
            "print(p.backend, 'torch' in sys.modules)\n")
    root = Path(__file__).resolve().parents[2]
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          cwd=root, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ['onnx', 'False']
    # In this process (torch loaded) the same planner, from the same graph, gives the same
    # configuration as the checkpoint it came from.
    fast = make_planner('padai', str(root / 'models/t_intersection/policy.pt'))
    slow = PadaiPlanner(str(root / 'models/t_intersection/policy.pt'), backend='torch')
    assert fast.config == slow.config and fast.backend == 'onnx'
