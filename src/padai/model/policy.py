"""The actor-critic: a shared state encoder, a Gaussian actor over the normalised primitive end
conditions and a value head.

The action is the 2-D normalised (target speed, target lateral offset) of a semantic motion
primitive in [-1, 1]. The Gaussian's mean is squashed by tanh into that box; samples are not
(PPO needs the log-probability of the sample itself), so the training loop clips what it sends
to the environment. Training samples; evaluation takes the mean.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, NamedTuple, Sequence

import numpy as np
import torch
from torch import nn
from torch.distributions import Normal

from padai.model.encoder import GridEncoder, POLYLINE_TYPES, VectorNetEncoder
from padai.model.layers import MLP


@dataclass(frozen=True)
class PolicyConfig:
    """Size and parametrisation of the actor-critic. The encoder follows the observation:
    a `grid` key gives the CNN, otherwise VectorNet."""

    width: int = 64
    """Feature width of the encoder (subgraph output, attention and state embedding)."""
    heads: int = 4
    """Attention heads of the global graph."""
    subgraph_layers: int = 3
    """Layers of the polyline subgraph (VectorNet: 3)."""
    global_layers: int = 1
    """Self-attention layers of the global graph (VectorNet: 1)."""
    head_hidden: int = 64
    """Width of the hidden layer of the actor and critic heads."""
    state_dependent_std: bool = False
    """The actor's log standard deviation is an output of the network (True) or one learned
    parameter per action dimension (False, as CleanRL and SB3)."""
    init_logstd: float = -0.5
    """Initial log standard deviation (of the parameter, or the bias of the std output)."""
    min_logstd: float = -5.0
    """Lower clamp of a state-dependent log standard deviation."""
    max_logstd: float = 1.0
    """Upper clamp of a state-dependent log standard deviation."""


class ActOutput(NamedTuple):
    """One decision for a batch of B observations (A: action dimensions)."""

    action: torch.Tensor
    """[B, A] the sample (training) or the mean (deterministic); unclipped."""
    logprob: torch.Tensor
    """[B] log-probability of `action` under the policy."""
    entropy: torch.Tensor
    """[B] entropy of the policy's Gaussian."""
    value: torch.Tensor
    """[B] the critic's state value."""


class ActorCritic(nn.Module):
    """Shared encoder; actor head (Gaussian mean, and std if state-dependent); critic head."""

    def __init__(self, encoder: nn.Module, state_dim: int, action_dim: int = 2,
                 head_hidden: int = 64, state_dependent_std: bool = False,
                 init_logstd: float = -0.5, min_logstd: float = -5.0, max_logstd: float = 1.0):
        super().__init__()
        self.encoder = encoder
        self.action_dim = action_dim
        self.state_dependent_std = state_dependent_std
        self.min_logstd, self.max_logstd = min_logstd, max_logstd
        actor_out = 2 * action_dim if state_dependent_std else action_dim
        self.actor = MLP(state_dim, head_hidden, actor_out, num_hidden=1, out_gain=0.01)
        self.critic = MLP(state_dim, head_hidden, 1, num_hidden=1, out_gain=1.0)
        if state_dependent_std:
            with torch.no_grad():
                self.actor.out.bias[action_dim:] = init_logstd
        else:
            # Not `log_std`: an exported output of that name clashes with onnxruntime's loader.
            self.action_logstd = nn.Parameter(torch.full((action_dim,), init_logstd))

    def forward(self, obs: Mapping[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor,
                                                                torch.Tensor]:
        """Observation (batched) -> (action mean [B, A] in (-1, 1), action std [B, A],
        value [B])."""
        state = self.encoder(obs).state  # [B, C]
        mean, logstd = self.gaussian(state)
        return mean, logstd.exp(), self.critic(state).squeeze(-1)

    def gaussian(self, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The actor head on encoded states [B, C]: the action mean [B, A] in (-1, 1) and the
        log standard deviation [B, A]."""
        head = self.actor(state)  # [B, A] or [B, 2A]
        mean = torch.tanh(head[:, :self.action_dim])
        if self.state_dependent_std:
            return mean, head[:, self.action_dim:].clamp(self.min_logstd, self.max_logstd)
        return mean, self.action_logstd.expand_as(mean)

    def act(self, obs: Mapping[str, torch.Tensor], deterministic: bool = False) -> ActOutput:
        """Sample an action (or take the mean if `deterministic`) with its log-probability,
        the entropy and the value."""
        mean, std, value = self(obs)
        dist = Normal(mean, std)
        action = mean if deterministic else dist.sample()
        return ActOutput(action, dist.log_prob(action).sum(-1), dist.entropy().sum(-1), value)

    def evaluate_actions(self, obs: Mapping[str, torch.Tensor], action: torch.Tensor
                         ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Log-probability [B] and entropy [B] of given actions [B, A], and the value [B]."""
        mean, std, value = self(obs)
        dist = Normal(mean, std)
        return dist.log_prob(action).sum(-1), dist.entropy().sum(-1), value

    def value(self, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """The critic's state value [B]."""
        return self.critic(self.encoder(obs).state).squeeze(-1)


def build_actor_critic(obs_shapes: Mapping[str, Sequence[int]], action_dim: int,
                       config: PolicyConfig = PolicyConfig()) -> ActorCritic:
    """The actor-critic for an observation of these per-key shapes (no batch dimension), e.g.
    {'vectors': (P, V, F), 'ego_state': (E,), ...}, or {'grid': (C, H, W), 'ego_state': (E,)}."""
    ego_dim = int(obs_shapes['ego_state'][0]) if 'ego_state' in obs_shapes else 0
    if 'grid' in obs_shapes:
        encoder: nn.Module = GridEncoder(int(obs_shapes['grid'][0]), ego_dim, config.width)
    else:
        encoder = VectorNetEncoder(
            feature_dim=int(obs_shapes['vectors'][-1]), ego_dim=ego_dim, width=config.width,
            heads=config.heads, subgraph_layers=config.subgraph_layers,
            global_layers=config.global_layers, num_polyline_types=len(POLYLINE_TYPES))
    return ActorCritic(encoder, config.width, action_dim, config.head_hidden,
                       config.state_dependent_std, config.init_logstd, config.min_logstd,
                       config.max_logstd)


def obs_to_torch(obs: Mapping[str, np.ndarray], device: str | torch.device = 'cpu'
                 ) -> dict[str, torch.Tensor]:
    """numpy observation (batched) -> tensors; floats as float32, masks and ints kept."""
    out = {}
    for key, value in obs.items():
        t = torch.as_tensor(np.asarray(value), device=device)
        out[key] = t.float() if t.is_floating_point() else t
    return out
