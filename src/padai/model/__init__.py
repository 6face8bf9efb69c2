"""Neural networks of Pad-AI: layers -> modules (VectorNet subgraph, global graph) -> encoders
-> the actor-critic. Dense padded tensors with masks throughout; torch is the only dependency.

The policy's files live beside them: `checkpoint` (weights, optimiser, normalisation statistics
and configs, read with the weights-only unpickler) and `export` (the ONNX graph and its
onnxruntime/torch runners). Training is `padai.learning`'s; the planners only load."""

from padai.model.encoder import EncoderOutput, GridEncoder, POLYLINE_TYPES, VectorNetEncoder
from padai.model.normalize import ObsNormalizer
from padai.model.policy import (ActorCritic, ActOutput, build_actor_critic, obs_to_torch,
                                PolicyConfig)

__all__ = ['ActOutput', 'ActorCritic', 'EncoderOutput', 'GridEncoder', 'ObsNormalizer',
           'POLYLINE_TYPES', 'PolicyConfig', 'VectorNetEncoder', 'build_actor_critic',
           'obs_to_torch']
