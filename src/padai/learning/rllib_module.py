"""The pieces RLlib runs inside its actors, for `padai.learning.rllib_engine`: the actor-critic
as a TorchRLModule and the episode counts. This module imports Ray; nothing imports it unless
the RLlib engine runs (or an RLlib checkpoint is converted).

`PadaiRLModule` holds a `padai.model.ActorCritic` as `agent`: its action distribution inputs
are the actor's (tanh mean, log standard deviation) for RLlib's diagonal Gaussian, its values
the critic's. Its model_config carries what the project's checkpoint needs besides the weights
('policy': the PolicyConfig, 'env': the EnvConfig, both plain), so an RLlib checkpoint of it
converts to a project checkpoint on its own (`rllib_engine.convert_checkpoint`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from ray.rllib.callbacks.callbacks import RLlibCallback
from ray.rllib.core.columns import Columns
from ray.rllib.core.rl_module.apis.value_function_api import ValueFunctionAPI
from ray.rllib.core.rl_module.torch import TorchRLModule

from padai.config import from_plain
from padai.model import build_actor_critic, PolicyConfig

# What PadaiMetrics counts over the finished episodes (lifetime sums on the env runners).
OUTCOMES = ('success', 'collision', 'timeout', 'offroad')
COUNTS = ('episodes', 'steps', 'return', 'risky_steps') + OUTCOMES


class PadaiRLModule(TorchRLModule, ValueFunctionAPI):
    """`padai.model.ActorCritic` as an RLlib TorchRLModule. model_config: 'policy' (a plain
    PolicyConfig), 'env' (a plain EnvConfig, carried for conversion) and optionally
    'initial_state' (an ActorCritic state dict to start from)."""

    def setup(self):
        shapes = {k: tuple(s.shape) for k, s in self.observation_space.spaces.items()}
        policy = from_plain(PolicyConfig, self.model_config.get('policy', {}), 'policy')
        self.agent = build_actor_critic(shapes, int(np.prod(self.action_space.shape)), policy)
        initial = self.model_config.get('initial_state')
        if initial is not None:
            self.agent.load_state_dict(initial)

    def _forward(self, batch: dict[str, Any], **kwargs) -> dict[str, Any]:
        return self._heads(self.agent.encoder(batch[Columns.OBS]).state)

    def _forward_train(self, batch: dict[str, Any], **kwargs) -> dict[str, Any]:
        state = self.agent.encoder(batch[Columns.OBS]).state
        return {**self._heads(state), Columns.EMBEDDINGS: state}

    def _heads(self, state: torch.Tensor) -> dict[str, torch.Tensor]:
        mean, logstd = self.agent.gaussian(state)
        return {Columns.ACTION_DIST_INPUTS: torch.cat([mean, logstd], dim=-1)}

    def compute_values(self, batch: dict[str, Any], embeddings: Any = None) -> torch.Tensor:
        if embeddings is None:
            embeddings = self.agent.encoder(batch[Columns.OBS]).state
        return self.agent.critic(embeddings).squeeze(-1)


class PadaiMetrics(RLlibCallback):
    """Counts how the finished episodes ended (the env's info['outcome']), their returns,
    steps and risky steps, as lifetime sums under 'padai/<count>'."""

    def on_episode_end(self, *, episode, prev_episode_chunks=None, metrics_logger=None,
                       **kwargs):
        chunks = [*(prev_episode_chunks or []), episode]
        infos = [info for chunk in chunks for info in chunk.get_infos()]
        outcome = str(infos[-1].get('outcome', '')) if infos else ''
        if outcome not in OUTCOMES:
            outcome = 'timeout' if episode.is_truncated else ''
        counts = {'episodes': 1, 'steps': sum(len(chunk) for chunk in chunks),
                  'return': float(sum(chunk.get_return() for chunk in chunks)),
                  'risky_steps': sum(bool(info.get('risky')) for info in infos),
                  **{name: int(name == outcome) for name in OUTCOMES}}
        for name, value in counts.items():
            metrics_logger.log_value(f'padai/{name}', value, reduce='lifetime_sum')
