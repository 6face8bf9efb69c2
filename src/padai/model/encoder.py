"""State encoders: the vectorised VectorNet encoder (the method) and a small CNN on the grid
observation (the ablation of the paper's Sec. IV-D).

Both take the observation as a mapping of batched tensors, keyed as the environment's Dict
observation space, and return an `EncoderOutput`: one state embedding for the policy and the
per-element features (polylines, or grid cells) with their mask, which a learned predictor
reuses with the same encoder class.
"""

from __future__ import annotations

from typing import Mapping, NamedTuple

import torch
from torch import nn

from padai.model.layers import MLP
from padai.model.modules import GlobalGraph, PolylineSubgraph

# Polyline types of the vectorised observation; 0 is padding.
POLYLINE_TYPES = ('pad', 'visible_region', 'lane', 'agent', 'ego_history')


class EncoderOutput(NamedTuple):
    """What an encoder returns (B: batch, N: elements, C: width)."""

    state: torch.Tensor
    """[B, C] state embedding: the ego token after the global graph."""
    elements: torch.Tensor
    """[B, N, C] features of each polyline (or grid cell); 0 where `element_mask` is False."""
    element_mask: torch.Tensor
    """[B, N] bool: True for a real element."""


class VectorNetEncoder(nn.Module):
    """Subgraph per polyline, then a global graph over the polylines and an ego-state token.

    Observation keys: `vectors` [B, P, V, F], `vector_mask` [B, P, V] (bool), `polyline_type`
    [B, P] (int, 0 = padding), `polyline_mask` [B, P] (bool), `ego_state` [B, E].
    A vector counts only where both its own mask and its polyline's mask are True, and a
    polyline only where it has such a vector, so padding never changes the output.
    """

    def __init__(self, feature_dim: int = 9, ego_dim: int = 8, width: int = 64, heads: int = 4,
                 subgraph_layers: int = 3, global_layers: int = 1,
                 num_polyline_types: int = len(POLYLINE_TYPES)):
        super().__init__()
        self.width = width
        self.subgraph = PolylineSubgraph(feature_dim, num_polyline_types, width, subgraph_layers)
        self.ego = MLP(ego_dim, width, width, num_hidden=1)
        self.global_graph = GlobalGraph(width, heads, global_layers)

    def forward(self, obs: Mapping[str, torch.Tensor]) -> EncoderOutput:
        """The observation (keys above, batched) -> EncoderOutput with N = P."""
        polyline_mask = obs['polyline_mask'].bool()
        vector_mask = obs['vector_mask'].bool() & polyline_mask.unsqueeze(-1)  # [B, P, V]
        polylines = self.subgraph(obs['vectors'], vector_mask, obs['polyline_type'].long())
        valid = vector_mask.any(dim=-1)  # [B, P]
        ego = self.ego(obs['ego_state']).unsqueeze(1)  # [B, 1, C]
        tokens = torch.cat([ego, polylines], dim=1)  # [B, 1 + P, C]
        mask = torch.cat([torch.ones_like(valid[:, :1]), valid], dim=1)  # [B, 1 + P]
        out = self.global_graph(tokens, mask)  # [B, 1 + P, C]
        return EncoderOutput(out[:, 0], out[:, 1:], valid)


class GridEncoder(nn.Module):
    """A small CNN on a bird's-eye grid `grid` [B, C, H, W], fused with `ego_state` [B, E]
    (when `ego_dim` > 0), for the grid-observation ablation.

    Three stride-2 convolutions; the cells of the last feature map are the elements.
    """

    def __init__(self, in_channels: int, ego_dim: int = 8, width: int = 64):
        super().__init__()
        self.width, self.ego_dim = width, ego_dim
        self.cnn = nn.Sequential(
            nn.Conv2d(in_channels, 32, 5, stride=2, padding=2), nn.ReLU(),
            nn.Conv2d(32, 64, 3, stride=2, padding=1), nn.ReLU(),
            nn.Conv2d(64, width, 3, stride=2, padding=1), nn.ReLU())
        self.ego = MLP(ego_dim, width, width, num_hidden=1) if ego_dim > 0 else None
        self.fuse = MLP(2 * width if ego_dim > 0 else width, width, width, num_hidden=1)

    def forward(self, obs: Mapping[str, torch.Tensor]) -> EncoderOutput:
        """The observation (`grid`, optionally `ego_state`) -> EncoderOutput, N = cells."""
        fmap = self.cnn(obs['grid'])  # [B, C, H', W']
        cells = fmap.flatten(2).transpose(1, 2)  # [B, H' W', C]
        pooled = cells.amax(dim=1)  # [B, C]
        if self.ego is not None:
            pooled = torch.cat([pooled, self.ego(obs['ego_state'])], dim=-1)  # [B, 2C]
        mask = torch.ones(cells.shape[:2], dtype=torch.bool, device=cells.device)
        return EncoderOutput(self.fuse(pooled), cells, mask)
