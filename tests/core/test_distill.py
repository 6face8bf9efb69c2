"""padai.learning.distill: one student from per-scenario teacher policies (`padai distill`)."""

import warnings

import pytest
import torch

from padai.config import ConfigError
from padai.decision.policy_io import EnvConfig
from padai.learning.distill import distill, policy_labeler
from padai.learning.env import PadaiEnv
from padai.learning.teacher import PretrainConfig
from padai.model.checkpoint import initial_checkpoint, load_checkpoint, policy_from_checkpoint
from padai.model.policy import PolicyConfig
from padai.planners import make_planner
from padai.shipped import shipped_policy
from padai.world.scenario import load_scenario

pytestmark = pytest.mark.slow  # distils twice: about 15 s on the idle development machine

TINY = PretrainConfig(episodes=1, epochs=2)


def teachers():
    return {name: shipped_policy(name) for name in ('t_intersection', 'crossroad')}


@pytest.fixture(scope='module')
def student(tmp_path_factory):
    out = tmp_path_factory.mktemp('distill') / 'student.pt'
    scalars = distill(teachers(), TINY, out, seed=3, log=lambda line: None)
    return out, scalars


def test_the_student_serves_every_teachers_scenario(student):
    out, scalars = student
    ckpt = load_checkpoint(out)
    assert ckpt['env']['scenario'] == 't_intersection'
    assert ckpt['env']['also_scenarios'] == ['crossroad']
    assert set(ckpt['distilled_from']) == {'t_intersection', 'crossroad'}
    for name in ('t_intersection', 'crossroad'):
        assert scalars[f'distill/{name}/samples'] > 0
    planner = make_planner('padai', str(out))
    for name in ('t_intersection', 'crossroad'):
        with warnings.catch_warnings():
            warnings.simplefilter('error')  # no "trained on another scenario"
            planner.reset(load_scenario(name))
    with pytest.warns(UserWarning, match='trained on t_intersection, planning in overtake'):
        planner.reset(load_scenario('overtake'))


def test_distillation_is_deterministic_and_moves_the_weights(student, tmp_path):
    out, _ = student
    again = tmp_path / 'again.pt'
    distill(teachers(), TINY, again, seed=3, log=lambda line: None)
    a, b = load_checkpoint(out)['model'], load_checkpoint(again)['model']
    assert all(torch.equal(a[k], b[k]) for k in a)
    init = load_checkpoint(shipped_policy('t_intersection'))['model']
    assert any(not torch.equal(a[k], init[k]) for k in a)


def test_the_labels_are_the_teachers_deterministic_actions():
    path = shipped_policy('crossroad')
    env = PadaiEnv(EnvConfig(scenario='crossroad'))
    obs, _ = env.reset(seed=5)
    agent, _ = policy_from_checkpoint(path)
    from padai.model import obs_to_torch

    with torch.no_grad():
        want = agent.act(obs_to_torch({k: v[None] for k, v in obs.items()}),
                         deterministic=True).action[0].double().numpy()
    assert (policy_labeler(path)(env, obs) == want).all()
    env.close()


def test_teachers_of_different_networks_are_refused(tmp_path):
    other = initial_checkpoint(tmp_path / 'narrow.pt', EnvConfig(scenario='crossroad'),
                               PolicyConfig(width=32))
    with pytest.raises(ConfigError, match='narrow.pt: .*differs from the first teacher'):
        distill({'t_intersection': shipped_policy('t_intersection'), 'crossroad': other}, TINY,
                tmp_path / 'student.pt', log=lambda line: None)
