"""VectorNet's two stages on dense padded polylines: the polyline subgraph and the global graph.

Gao et al., VectorNet (CVPR 2020): each polyline (the visible-region boundary, a lane line, an
observed agent's history, the ego's history) is a set of vectors; a subgraph encodes it into one
feature, and a global graph lets the polyline features interact by self-attention.
"""

from __future__ import annotations

import torch
from torch import nn

from padai.model.layers import MaskedSelfAttention, MLPBlock, PoolConcatBlock


class PolylineSubgraph(nn.Module):
    """Per-polyline encoder (VectorNet's subgraph): an MLP on each vector, then `num_layers - 1`
    MLPs on each vector's feature concatenated with its polyline's max-pooled feature, and a
    max-pool over the vectors.

    The polyline type enters as a one-hot concatenated to every vector's features. Inner
    features are `width // 2` wide (a concatenation is `width` wide), the last layer's `width`.
    (VectorNet concatenates after the last layer too, which only repeats the pooled half.)
    Only polylines with at least one valid vector are computed; the others come out as 0.
    """

    def __init__(self, feature_dim: int, num_types: int, width: int = 64, num_layers: int = 3):
        super().__init__()
        if width % 2 or num_layers < 2:
            raise ValueError(f'subgraph: expected an even width and 2 or more layers, got '
                             f'width {width}, {num_layers} layers')
        self.num_types, self.width = num_types, width
        self.first = MLPBlock(feature_dim + num_types, width // 2)
        outs = [width // 2] * (num_layers - 2) + [width]
        self.layers = nn.ModuleList(PoolConcatBlock(width // 2, o) for o in outs)

    def forward(self, vectors: torch.Tensor, vector_mask: torch.Tensor,
                polyline_type: torch.Tensor) -> torch.Tensor:
        """vectors [B, P, V, F], vector_mask [B, P, V] (bool), polyline_type [B, P] (int)
        -> polyline features [B, P, width] (0 for a polyline without a valid vector)."""
        b, p, v, f = vectors.shape
        # Pack the polylines that have a valid vector: padding is often more than half.
        real = vector_mask.any(dim=-1).reshape(b * p).nonzero().squeeze(1)  # [M]
        x = vectors.reshape(b * p, v, f)[real]  # [M, V, F]
        mask = vector_mask.reshape(b * p, v)[real].unsqueeze(-1).to(x.dtype)  # [M, V, 1]
        types = torch.arange(self.num_types, device=polyline_type.device)
        one_hot = (polyline_type.reshape(b * p)[real].unsqueeze(-1) == types).to(x.dtype)
        x = torch.cat([x, one_hot.unsqueeze(1).expand(-1, v, -1)], dim=-1)  # [M, V, F + T]
        # ReLU outputs are >= 0, so zeroed padded vectors never win a max-pool.
        h = self.first(x) * mask  # [M, V, W/2]
        for layer in self.layers:
            h = layer(h, mask)  # [M, V, W/2], the last [M, V, W]
        feats = h.amax(dim=1)  # [M, W]
        out = feats.new_zeros(b * p, self.width).index_copy(0, real, feats)  # [B * P, W]
        return out.reshape(b, p, self.width)  # [B, P, W]


class GlobalGraphLayer(nn.Module):
    """A pre-norm transformer layer: masked self-attention and a feed-forward block, each with
    a residual connection."""

    def __init__(self, width: int, heads: int):
        super().__init__()
        self.norm_attn = nn.LayerNorm(width)
        self.attn = MaskedSelfAttention(width, heads)
        self.norm_ff = nn.LayerNorm(width)
        self.ff = nn.Sequential(nn.Linear(width, 2 * width), nn.ReLU(),
                                nn.Linear(2 * width, width))

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """x [B, N, C], mask [B, N] -> [B, N, C]."""
        x = x + self.attn(self.norm_attn(x), mask)
        return x + self.ff(self.norm_ff(x))


class GlobalGraph(nn.Module):
    """Fully connected graph over the polyline features, as `num_layers` of masked multi-head
    self-attention; padded polylines are neither attended nor returned (their outputs are 0)."""

    def __init__(self, width: int = 64, heads: int = 4, num_layers: int = 1):
        super().__init__()
        self.layers = nn.ModuleList(GlobalGraphLayer(width, heads) for _ in range(num_layers))
        self.norm = nn.LayerNorm(width)

    def forward(self, tokens: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """tokens [B, N, C], mask [B, N] (bool, at least one True a row) -> [B, N, C]."""
        x = tokens
        for layer in self.layers:
            x = layer(x, mask)
        return self.norm(x) * mask.unsqueeze(-1).to(x.dtype)
