"""The Ray RLlib engine (`padai train --engine rllib`) and `padai eval --ray`: a tiny RLlib run
on the local machine trains, is deterministic, converts to the project's checkpoint and is
served by `padai export` and `padai eval`; the TorchRLModule computes what the actor-critic
does; Ray's evaluation gives the serial runs; bad settings are refused with one line.

Ray is the optional extra (`make setup EXTRAS=rllib`, which CI installs): without it the tests
that need it are skipped, and the others check the message that says how to install it."""

import json
import subprocess
import sys
from importlib.util import find_spec

import numpy as np
import pytest
import torch

from padai.config import ConfigError
from padai.model.checkpoint import check_policy, load_checkpoint
from padai.ray_cluster import require

needs_ray = pytest.mark.skipif(find_spec('ray') is None,
                               reason='ray[rllib] is the optional extra: make setup EXTRAS=rllib')

# Two RLlib iterations of 32 steps (2 environments x 16), a handful of seconds.
TINY = ('--scenario', 'crossroad', '--total-steps', '64', '--num-envs', '2', '--num-steps', '16',
        '--num-minibatches', '2', '--update-epochs', '2', '--eval-episodes', '1',
        '--no-tensorboard', '--width', '16')


def padai(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'padai.tools.cli', *args], capture_output=True,
                          text=True, timeout=timeout)


@pytest.fixture(scope='module')
def rllib_runs(tmp_path_factory):
    """Two same-seed tiny RLlib runs with 2 env runners (Ray actors): their folders."""
    if find_spec('ray') is None:
        pytest.skip('ray[rllib] is the optional extra: make setup EXTRAS=rllib')
    root = tmp_path_factory.mktemp('rllib')
    outs = []
    for name in ('a', 'b'):
        out = root / name
        done = padai('train', '--engine', 'rllib', '--num-env-runners', '2', *TINY,
                     '--out', str(out))
        assert done.returncode == 0, done.stderr[-3000:]
        outs.append(out)
    return outs


@pytest.mark.slow
def test_rllib_run_writes_the_projects_files(rllib_runs):
    out = rllib_runs[0]
    for name in ('last.pt', 'best.pt', 'scalars.csv', 'training_curve.png', 'config.json',
                 'checkpoints/step_000000064.pt', 'rllib/rllib_checkpoint.json'):
        assert (out / name).is_file(), name
    assert json.loads((out / 'config.json').read_text())['engine'] == 'rllib'
    ckpt = load_checkpoint(out / 'last.pt')
    check_policy(ckpt, out / 'last.pt')  # the project's own policy checkpoint
    assert ckpt['global_step'] == 64 and ckpt['update'] == 2
    assert ckpt['env']['scenario'] == 'crossroad' and ckpt['policy_config']['width'] == 16
    tags = (out / 'scalars.csv').read_text()
    for tag in ('losses/policy_loss', 'losses/value_loss', 'charts/SPS', 'eval/success_rate'):
        assert tag in tags


@pytest.mark.slow
def test_rllib_run_is_deterministic(rllib_runs):
    a, b = (load_checkpoint(out / 'last.pt')['model'] for out in rllib_runs)
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    csv_a, csv_b = ((out / 'scalars.csv').read_text().splitlines() for out in rllib_runs)
    losses = [line.split(',')[2:] for line in csv_a if ',losses/' in line]
    assert losses == [line.split(',')[2:] for line in csv_b if ',losses/' in line]
    assert len(losses) == 2 * 4  # two iterations, four losses each


def _fresh_weights(width: int) -> dict:
    from padai.decision.policy_io import EnvConfig
    from padai.model import build_actor_critic, PolicyConfig
    from padai.perception.observe import observation_shapes

    shapes = {k: s for k, (s, _) in observation_shapes(EnvConfig().observation).items()}
    torch.manual_seed(1)
    return build_actor_critic(shapes, 2, PolicyConfig(width=width)).state_dict()


@pytest.mark.slow
def test_rllibs_own_checkpoint_converts_to_the_same_policy(rllib_runs, tmp_path):
    run = rllib_runs[0]
    assert (run / 'rllib' / 'learner_group').is_dir()  # Algorithm.save_to_path's layout
    out = tmp_path / 'converted.pt'
    done = padai('convert-rllib', str(run / 'rllib'), '-o', str(out))
    assert done.returncode == 0, done.stderr
    converted, last = load_checkpoint(out), load_checkpoint(run / 'last.pt')
    check_policy(converted, out)
    assert converted['model'].keys() == last['model'].keys()
    assert all(torch.equal(converted['model'][k], last['model'][k]) for k in last['model'])
    for key in ('env', 'policy_config', 'obs_shapes', 'action_dim', 'obs_norm_keys'):
        assert converted[key] == last[key], key
    done = padai('convert-rllib', str(tmp_path), '-o', str(tmp_path / 'x.pt'))
    assert done.returncode == 2 and f'{tmp_path}: not an RLlib checkpoint' in done.stderr


@pytest.mark.slow
def test_rllib_policy_is_served_by_export_and_eval(rllib_runs, tmp_path):
    ckpt = rllib_runs[0] / 'last.pt'
    done = padai('export', '--checkpoint', str(ckpt))
    assert done.returncode == 0, done.stderr
    assert ckpt.with_suffix('.onnx').is_file()
    out = tmp_path / 'eval.json'
    done = padai('eval', '--scenario', 'crossroad', '--planner', 'padai', '--checkpoint',
                 str(ckpt), '--episodes', '2', '--seed', '2000', '--json', str(out))
    assert done.returncode == 0, done.stderr
    results = json.loads(out.read_text())
    assert results['checkpoint'] == str(ckpt) and len(results['runs']) == 2


@pytest.mark.slow
@needs_ray
def test_two_learner_actors_train_a_policy_the_project_serves(tmp_path):
    """--num-learners 2: torch DDP over two Ray actors; the weights come back from them."""
    out = tmp_path / 'run'
    done = padai('train', '--engine', 'rllib', '--num-learners', '2', *TINY, '--out', str(out))
    assert done.returncode == 0, done.stderr[-3000:]
    ckpt = load_checkpoint(out / 'last.pt')
    check_policy(ckpt, out / 'last.pt')
    init = _fresh_weights(width=16)
    assert ckpt['model'].keys() == init.keys()


@pytest.mark.slow
@needs_ray
def test_an_rllib_run_over_two_scenarios_draws_both_and_names_them(tmp_path):
    """`--scenario A B` on RLlib: each env runner builds the same several-scenario environment
    as the local engine (`EnvConfig.also_scenarios`), the checkpoint names both, and the
    policy it gives drives either."""
    out = tmp_path / 'run'
    assert TINY[:2] == ('--scenario', 'crossroad')
    done = padai('train', '--engine', 'rllib', '--scenario', 't_intersection', 'crossroad',
                 *TINY[2:], '--out', str(out))
    assert done.returncode == 0, done.stderr[-3000:]
    ckpt = load_checkpoint(out / 'last.pt')
    check_policy(ckpt, out / 'last.pt')
    assert (ckpt['env']['scenario'], ckpt['env']['also_scenarios']) == (
        't_intersection', ['crossroad'])
    for scenario in ('t_intersection', 'crossroad'):
        done = padai('eval', '--scenario', scenario, '--planner', 'padai', '--checkpoint',
                     str(out / 'last.pt'), '--episodes', '1', '--seed', '2000')
        assert done.returncode == 0, done.stderr[-3000:]


@pytest.mark.slow
@needs_ray
def test_rl_module_computes_what_the_actor_critic_does():
    from ray.rllib.core.columns import Columns
    from ray.rllib.core.distribution.torch.torch_distribution import TorchDiagGaussian

    from padai.decision.policy_io import EnvConfig
    from padai.learning.env import PadaiEnv
    from padai.learning.ppo import stack_obs
    from padai.learning.rllib_module import PadaiRLModule
    from padai.model import obs_to_torch

    env = PadaiEnv(EnvConfig(scenario='crossroad'))
    weights = _fresh_weights(width=16)
    weights['action_logstd'] = torch.tensor([-0.3, 0.2])
    module = PadaiRLModule(observation_space=env.observation_space,
                           action_space=env.action_space,
                           model_config={'policy': {'width': 16}, 'initial_state': weights})
    observations = [env.reset(seed=s)[0] for s in range(3)]
    batch = {Columns.OBS: obs_to_torch(stack_obs(observations))}
    actions = torch.tensor([[0.1, -0.4], [1.3, 0.0], [-0.7, 0.9]])
    with torch.no_grad():
        out = module.forward_train(batch)
        dist = TorchDiagGaussian.from_logits(out[Columns.ACTION_DIST_INPUTS])
        logp, _, value = module.agent.evaluate_actions(batch[Columns.OBS], actions)
        assert torch.allclose(dist.logp(actions), logp, atol=1e-5)
        assert torch.allclose(module.compute_values(batch, out[Columns.EMBEDDINGS]), value)
        assert torch.allclose(module.compute_values(batch), value)
        mean = module.agent.act(batch[Columns.OBS], deterministic=True).action
        assert torch.allclose(dist.to_deterministic().sample(), mean)
    assert module.agent.state_dict().keys() == weights.keys()


@pytest.mark.slow
@needs_ray
def test_eval_on_ray_gives_the_serial_runs(tmp_path):
    from padai.evaluation.evaluate import EvalConfig, evaluate

    serial = evaluate(EvalConfig('crossroad', 'constant_speed', episodes=4, seed=2000))
    out = tmp_path / 'ray.json'
    done = padai('eval', '--scenario', 'crossroad', '--planner', 'constant_speed', '--episodes',
                 '4', '--seed', '2000', '--workers', '2', '--ray', '--json', str(out))
    assert done.returncode == 0, done.stderr
    on_ray = json.loads(out.read_text())
    assert on_ray['runs'] == json.loads(json.dumps(serial['runs']))
    assert on_ray['workers'] == 2
    assert np.isclose(on_ray['success_rate'], serial['success_rate'])


@needs_ray
@pytest.mark.parametrize('options, message', [
    (('--norm-obs',), '--norm-obs: not with --engine rllib (the RLlib engine trains on raw '
     'observations)'),
    (('--num-env-runners', '3'), '--num-envs 2: must split evenly over --num-env-runners 3'),
    (('--num-env-runners', '-1'), '--num-env-runners: expected 0 or more, got -1'),
    (('--teacher', 'overtake'), '--teacher: not with --engine rllib (behaviour cloning is '
     "the local engine's)"),
    (('--num-learners', '3'), '--num-learners 3: must divide the minibatch of 16 samples '
     '(each learner takes an equal share of every minibatch)'),
    (('--sync',), '--sync: not with --engine rllib (--num-env-runners 0 samples in this '
     'process)'),
])
def test_rllib_settings_it_cannot_run_are_refused(tmp_path, options, message):
    done = padai('train', '--engine', 'rllib', *TINY, *options, '--out', str(tmp_path / 'run'))
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [f'padai train: error: {message}'], done.stderr
    assert not (tmp_path / 'run').exists()  # refused before anything was written


@pytest.mark.slow
@needs_ray
def test_a_run_larger_than_the_ray_cluster_is_refused(tmp_path):
    out = tmp_path / 'run'
    out.mkdir()
    (out / 'last.pt').write_bytes(b'an earlier run')
    done = padai('train', '--engine', 'rllib', *TINY, '--num-envs', '64', '--total-steps',
                 '1024', '--num-env-runners', '64', '--out', str(out), '--overwrite')
    assert done.returncode == 2
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith('padai train: error: the Ray cluster has ') and last.endswith(
        'CPUs, the run asks for 64 (--num-env-runners 64, --num-learners 0, '
        '--gpus-per-learner 0)'), done.stderr
    assert (out / 'last.pt').read_bytes() == b'an earlier run'  # refused before --overwrite


def test_ray_options_need_their_engine(tmp_path):
    done = padai('train', *TINY, '--num-env-runners', '2', '--out', str(tmp_path / 'run'))
    assert done.returncode == 2 and 'options of --engine rllib' in done.stderr
    done = padai('eval', '--scenario', 'crossroad', '--planner', 'constant_speed', '--episodes',
                 '1', '--address', 'auto')
    assert done.returncode == 2 and '--address: only with --ray' in done.stderr


def test_a_missing_extra_says_how_to_install_it():
    with pytest.raises(ConfigError, match=r'--engine rllib needs padai_no_such_module, an '
                       r'optional extra .*make setup EXTRAS=rllib'):
        require('padai_no_such_module.rllib', '--engine rllib')
