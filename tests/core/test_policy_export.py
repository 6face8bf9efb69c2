"""ONNX export of the policy: onnxruntime agrees with torch on real observations of any number
of valid polylines, at any batch size; the graph loads, carries its metadata and bakes in the
normalisation."""

import numpy as np
import pytest
import torch
from policy_checkpoints import briefly_trained

from padai.decision.policy_io import EnvConfig
from padai.learning.env import PadaiEnv
from padai.model.checkpoint import load_checkpoint
from padai.model.export import export_onnx, file_sha256, OnnxPolicy, OUTPUTS, SHA_KEY, TorchPolicy
from padai.tools.cli import main

# Slow: every test needs `exported`, a PPO update and an ONNX export (about 10 s).
pytestmark = pytest.mark.slow

TOLERANCE = 1e-5


@pytest.fixture(scope='module')
def exported(tmp_path_factory):
    """(checkpoint, its ONNX graph) of a briefly trained policy with normalised vectors."""
    ckpt = briefly_trained(tmp_path_factory.mktemp('export'), 'crossroad', t_exec_s=1.0)
    return ckpt, export_onnx(ckpt, ckpt.with_name('graph.onnx'))


@pytest.fixture(scope='module')
def observations():
    """Real observations from PadaiEnv in all three scenarios, along episodes (seen agents
    come and go, lanes enter and leave the range), so the valid counts differ."""
    out = []
    for scenario, mode in (('crossroad', 'both'), ('overtake', 'several'),
                           ('t_intersection', 'late')):
        env = PadaiEnv(EnvConfig(scenario=scenario))
        obs, _ = env.reset(seed=1, options={'mode': mode})
        for _ in range(6):
            out.append(obs)
            obs, _, terminated, truncated, _ = env.step(np.array([0.4, 0.3], np.float32))
            if terminated or truncated:
                break
    return out


def batch(items):
    return {k: np.stack([o[k] for o in items]) for k in items[0]}


def test_onnx_matches_torch_on_real_observations(exported, observations):
    ckpt, graph = exported
    counts = {int(o['polyline_mask'].sum()) for o in observations}
    assert len(counts) >= 4, counts  # different numbers of valid polylines
    onnx, reference = OnnxPolicy(graph), TorchPolicy(ckpt)
    torch.set_num_threads(1)
    worst = 0.0
    for items in ([observations[0]], observations[:2], observations):  # batch 1, 2 and N
        x = batch(items)
        mean, value = onnx(x)
        mean_t, value_t = reference(x)
        assert mean.shape == (len(items), 2) and value.shape == (len(items),)
        np.testing.assert_allclose(mean, mean_t, rtol=0, atol=TOLERANCE)
        np.testing.assert_allclose(value, value_t, rtol=0, atol=TOLERANCE)
        worst = max(worst, float(np.abs(mean - mean_t).max()),
                    float(np.abs(value - value_t).max()))
    # Every element alone gives what it gives inside the batch (no cross-talk through padding).
    single = np.concatenate([onnx(batch([o]))[0] for o in observations])
    np.testing.assert_allclose(single, onnx(batch(observations))[0], rtol=0, atol=TOLERANCE)
    print(f'ONNX vs torch, max deviation {worst:.2e}')


def test_normalisation_is_baked_in(exported, observations):
    ckpt, graph = exported
    stats = load_checkpoint(ckpt)['obs_norm']
    assert not torch.allclose(stats['stats.vectors.mean'], torch.zeros(9).double())  # trained
    x = batch(observations[:2])
    shifted = dict(x, ego_state=x['ego_state'] + 1.0)
    onnx = OnnxPolicy(graph)
    assert not np.allclose(onnx(x)[1], onnx(shifted)[1])  # the value sees the raw input


def test_graph_interface_and_metadata(exported):
    ckpt, graph = exported
    policy = OnnxPolicy(graph)
    inputs = {i.name: i for i in policy.session.get_inputs()}
    assert list(inputs) == list(load_checkpoint(ckpt)['obs_shapes'])  # the env's key order
    assert set(inputs) == {'vectors', 'vector_mask', 'polyline_type', 'polyline_mask',
                           'ego_state'}
    assert all(isinstance(i.shape[0], str) for i in inputs.values())  # dynamic batch
    assert inputs['vectors'].shape[1:] == [48, 20, 9]
    assert [o.name for o in policy.session.get_outputs()] == list(OUTPUTS)
    assert policy.metadata[SHA_KEY] == file_sha256(ckpt)
    assert policy.startup_s < 1.0


def test_export_command(exported, tmp_path, capsys):
    ckpt, _ = exported
    assert main(['export', '--checkpoint', str(tmp_path / 'none.pt')]) == 2
    assert 'no such checkpoint' in capsys.readouterr().err
