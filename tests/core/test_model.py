"""The VectorNet encoder and the actor-critic: shapes, masking, permutation invariance,
gradients, the grid ablation and observation normalisation."""

import pytest
import torch

from padai.model import (ActorCritic, build_actor_critic, GridEncoder, ObsNormalizer, PolicyConfig,
                         VectorNetEncoder)
from padai.model.layers import masked_max_pool

P, V, F, E, B = 7, 5, 9, 6, 4
SHAPES = {'vectors': (P, V, F), 'vector_mask': (P, V), 'polyline_type': (P,),
          'polyline_mask': (P,), 'ego_state': (E,)}


def make_obs(batch: int = B, seed: int = 0) -> dict[str, torch.Tensor]:
    """Random observations; the last two polylines are padding, polylines have 2..V vectors."""
    g = torch.Generator().manual_seed(seed)
    lengths = torch.randint(2, V + 1, (batch, P), generator=g)
    vector_mask = torch.arange(V) < lengths.unsqueeze(-1)  # [B, P, V]
    polyline_mask = torch.ones(batch, P, dtype=torch.bool)
    polyline_mask[:, -2:] = False
    vector_mask &= polyline_mask.unsqueeze(-1)
    vectors = torch.randn(batch, P, V, F, generator=g) * vector_mask.unsqueeze(-1)
    types = torch.randint(1, 5, (batch, P), generator=g) * polyline_mask
    return {'vectors': vectors, 'vector_mask': vector_mask, 'polyline_type': types,
            'polyline_mask': polyline_mask, 'ego_state': torch.randn(batch, E, generator=g)}


@pytest.fixture
def encoder() -> VectorNetEncoder:
    torch.manual_seed(0)
    return VectorNetEncoder(feature_dim=F, ego_dim=E, width=32, heads=4).eval()


def test_encoder_shapes(encoder):
    out = encoder(make_obs())
    assert out.state.shape == (B, 32)
    assert out.elements.shape == (B, P, 32)
    assert out.element_mask.shape == (B, P)
    assert not out.element_mask[:, -2:].any()
    assert torch.all(out.elements[:, -2:] == 0)


def test_padding_does_not_change_the_output(encoder):
    obs = make_obs()
    ref = encoder(obs)
    noisy = dict(obs)
    garbage = torch.randn_like(obs['vectors']) * 100
    # Padded vectors inside real polylines, and whole padded polylines, hold garbage.
    noisy['vectors'] = torch.where(obs['vector_mask'].unsqueeze(-1), obs['vectors'], garbage)
    noisy['polyline_type'] = torch.where(obs['polyline_mask'], obs['polyline_type'], 3)
    noisy['vector_mask'] = obs['vector_mask'] | ~obs['polyline_mask'].unsqueeze(-1)
    out = encoder(noisy)
    torch.testing.assert_close(out.state, ref.state)
    torch.testing.assert_close(out.elements, ref.elements)


def test_extra_padding_does_not_change_the_output(encoder):
    obs = make_obs()
    longer = {k: v for k, v in obs.items()}
    pad = 3
    longer['vectors'] = torch.cat([obs['vectors'], torch.randn(B, pad, V, F)], dim=1)
    longer['vector_mask'] = torch.cat([obs['vector_mask'], torch.ones(B, pad, V, dtype=bool)], 1)
    longer['polyline_type'] = torch.cat([obs['polyline_type'], torch.full((B, pad), 2)], 1)
    longer['polyline_mask'] = torch.cat([obs['polyline_mask'], torch.zeros(B, pad, dtype=bool)],
                                        1)
    torch.testing.assert_close(encoder(longer).state, encoder(obs).state)


def test_permutation_invariance_over_polylines(encoder):
    obs = make_obs()
    perm = torch.randperm(P, generator=torch.Generator().manual_seed(3))
    shuffled = {k: (v[:, perm] if k != 'ego_state' else v) for k, v in obs.items()}
    ref, out = encoder(obs), encoder(shuffled)
    torch.testing.assert_close(out.state, ref.state, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(out.elements, ref.elements[:, perm], atol=1e-5, rtol=1e-5)


def test_polyline_type_and_content_matter(encoder):
    obs = make_obs()
    other = dict(obs)
    other['polyline_type'] = torch.where(obs['polyline_mask'], (obs['polyline_type'] % 4) + 1, 0)
    assert not torch.allclose(encoder(other).state, encoder(obs).state)
    other = dict(obs)
    other['vectors'] = obs['vectors'] * 2
    assert not torch.allclose(encoder(other).state, encoder(obs).state)


def test_empty_scene_is_finite(encoder):
    obs = make_obs()
    obs['polyline_mask'] = torch.zeros_like(obs['polyline_mask'])
    out = encoder(obs)
    assert torch.isfinite(out.state).all()


@pytest.mark.parametrize('state_dependent_std', [False, True])
def test_gradients_reach_every_parameter(state_dependent_std):
    torch.manual_seed(0)
    model = build_actor_critic(SHAPES, 2, PolicyConfig(width=32, state_dependent_std=(
        state_dependent_std)))
    obs = make_obs()
    obs['polyline_mask'][0] = False  # an empty scene in the batch must not give NaN gradients
    action = torch.rand(B, 2) * 2 - 1
    logprob, entropy, value = model.evaluate_actions(obs, action)
    (logprob.mean() + entropy.mean() + value.pow(2).mean()).backward()
    for name, p in model.named_parameters():
        assert p.grad is not None and torch.isfinite(p.grad).all(), name
        assert p.grad.abs().sum() > 0, name


def test_actor_critic_act():
    torch.manual_seed(0)
    model = build_actor_critic(SHAPES, 2, PolicyConfig(width=32))
    assert isinstance(model, ActorCritic)
    obs = make_obs()
    det = model.act(obs, deterministic=True)
    assert det.action.shape == (B, 2) and det.value.shape == (B,)
    assert det.action.abs().max() < 1
    torch.testing.assert_close(model.act(obs, deterministic=True).action, det.action)
    sampled = model.act(obs)
    assert not torch.allclose(sampled.action, det.action)
    logprob, entropy, _ = model.evaluate_actions(obs, sampled.action)
    torch.testing.assert_close(logprob, sampled.logprob)
    assert 'action_logstd' in dict(model.named_parameters())
    assert not any('log_std' in n for n, _ in model.named_parameters())


def test_grid_encoder():
    torch.manual_seed(0)
    enc = GridEncoder(in_channels=3, ego_dim=E, width=32)
    out = enc({'grid': torch.rand(B, 3, 64, 64), 'ego_state': torch.randn(B, E)})
    assert out.state.shape == (B, 32) and out.elements.shape == (B, 64, 32)
    model = build_actor_critic({'grid': (3, 64, 64), 'ego_state': (E,)}, 2)
    assert isinstance(model.encoder, GridEncoder)
    mean, std, value = model({'grid': torch.rand(2, 3, 64, 64), 'ego_state': torch.randn(2, E)})
    assert mean.shape == std.shape == (2, 2) and value.shape == (2,)


def test_masked_max_pool():
    x = torch.tensor([[[1.0], [5.0], [3.0]], [[-2.0], [-1.0], [9.0]]])  # [2, 3, 1]
    mask = torch.tensor([[True, False, True], [False, False, False]])
    assert masked_max_pool(x, mask, dim=1).flatten().tolist() == [3.0, 0.0]


def test_obs_normalizer():
    norm = ObsNormalizer(SHAPES, keys=('ego_state', 'vectors'))
    batches = [make_obs(seed=s) for s in range(20)]
    for obs in batches:
        obs['ego_state'] = obs['ego_state'] * 3 + 5
        norm.update(obs)
    all_ego = torch.cat([b['ego_state'] for b in batches])
    # The statistics start from a tiny prior count (1e-4), hence the tolerance.
    torch.testing.assert_close(norm.stats['ego_state'].mean, all_ego.double().mean(0),
                               rtol=1e-4, atol=1e-4)
    torch.testing.assert_close(norm.stats['ego_state'].var,
                               all_ego.double().var(0, unbiased=False), rtol=1e-3, atol=1e-3)
    out = norm(batches[0])
    assert out['ego_state'].abs().mean() < 2
    pad = ~(batches[0]['vector_mask'])
    assert torch.all(out['vectors'][pad] == 0)
    assert out['polyline_type'] is batches[0]['polyline_type']
    loaded = ObsNormalizer(SHAPES, keys=('ego_state', 'vectors'))
    loaded.load_state_dict(norm.state_dict())
    torch.testing.assert_close(loaded(batches[1])['vectors'], norm(batches[1])['vectors'])
    assert not list(ObsNormalizer(SHAPES, keys=()).state_dict())
