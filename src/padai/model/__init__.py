"""Neural networks of Pad-AI: layers -> modules (VectorNet subgraph, global graph) -> encoders
-> the actor-critic. Dense padded tensors with masks throughout; torch is the only dependency."""

from padai.model.encoder import EncoderOutput, GridEncoder, POLYLINE_TYPES, VectorNetEncoder
from padai.model.normalize import ObsNormalizer
from padai.model.policy import ActOutput, ActorCritic, build_actor_critic, PolicyConfig

__all__ = ['ActOutput', 'ActorCritic', 'EncoderOutput', 'GridEncoder', 'ObsNormalizer',
           'POLYLINE_TYPES', 'PolicyConfig', 'VectorNetEncoder', 'build_actor_critic']
