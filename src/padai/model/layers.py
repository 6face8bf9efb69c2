"""Building blocks of the networks: MLP blocks and masked pooling over padded sets.

Everything works on dense, padded tensors with boolean masks (True = real entry), so that no
graph library or custom operator is needed and the models export to ONNX as they are.
"""

from __future__ import annotations

import math

import torch
from torch import nn


class MLPBlock(nn.Module):
    """Linear -> LayerNorm -> ReLU, applied to the last dimension."""

    def __init__(self, in_dim: int, out_dim: int):
        super().__init__()
        self.linear = nn.Linear(in_dim, out_dim)
        self.norm = nn.LayerNorm(out_dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """[..., in_dim] -> [..., out_dim]."""
        return torch.relu(self.norm(self.linear(x)))


class PoolConcatBlock(nn.Module):
    """MLPBlock on each element concatenated with its set's max-pool, [x_i, max_j x_j], for
    sets of padded elements (VectorNet's subgraph layer).

    Computed as two linear maps, W [x, p] = W_x x + W_p p, so that the concatenation (the pooled
    feature repeated for every element) is never materialised: the same function, a quarter
    faster on CPU.
    """

    def __init__(self, in_dim: int, out_dim: int):
        super().__init__()
        self.linear_x = nn.Linear(in_dim, out_dim)
        self.linear_pool = nn.Linear(in_dim, out_dim, bias=False)
        self.norm = nn.LayerNorm(out_dim)

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """x [S, N, in_dim] >= 0 and 0 where padded, mask [S, N, 1] (float) -> [S, N, out_dim],
        0 where padded."""
        pooled = x.amax(dim=1, keepdim=True)  # [S, 1, in_dim]; padding (0) never exceeds
        y = self.linear_x(x) + self.linear_pool(pooled)  # [S, N, out_dim]
        return torch.relu(self.norm(y)) * mask


class MLP(nn.Module):
    """`num_hidden` MLP blocks of width `hidden_dim`, then a plain linear output layer.

    `out_gain` scales the orthogonal initialisation of the output layer (CleanRL's heads: 0.01
    for the policy mean, so that the first policy is close to uniform, 1.0 for the value); None
    keeps PyTorch's default initialisation.
    """

    def __init__(self, in_dim: int, hidden_dim: int, out_dim: int, num_hidden: int = 1,
                 out_gain: float | None = None):
        super().__init__()
        dims = [in_dim] + [hidden_dim] * num_hidden
        self.blocks = nn.Sequential(*(MLPBlock(a, b) for a, b in zip(dims[:-1], dims[1:])))
        self.out = nn.Linear(dims[-1], out_dim)
        if out_gain is not None:
            nn.init.orthogonal_(self.out.weight, out_gain)
            nn.init.zeros_(self.out.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """[..., in_dim] -> [..., out_dim]."""
        return self.out(self.blocks(x))


def masked_max_pool(x: torch.Tensor, mask: torch.Tensor, dim: int) -> torch.Tensor:
    """Max over `dim` of the entries where `mask` is True; 0 where there is none.

    x: [..., N, ..., C], mask: x's shape without C (bool). Masked entries never win and get
    no gradient, so padding cannot change the result.
    """
    filled = x.masked_fill(~mask.unsqueeze(-1), -math.inf)
    pooled = filled.amax(dim=dim)
    any_valid = mask.any(dim=dim).unsqueeze(-1)
    return torch.where(any_valid, pooled, torch.zeros_like(pooled))


class MaskedSelfAttention(nn.Module):
    """Multi-head self-attention over a padded set of tokens; padded tokens are never attended.

    No positional encoding: the output of each real token is invariant to the order of the
    others. Every row of the mask needs at least one True (the callers always keep the ego
    token), or that row's softmax is undefined.
    """

    def __init__(self, dim: int, heads: int):
        super().__init__()
        if dim % heads:
            raise ValueError(f'attention width {dim} is not divisible by {heads} heads')
        self.heads, self.head_dim = heads, dim // heads
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """x [B, N, C], mask [B, N] (bool) -> [B, N, C]."""
        b, n, c = x.shape
        qkv = self.qkv(x).reshape(b, n, 3, self.heads, self.head_dim)  # [B, N, 3, H, D]
        q, k, v = qkv.permute(2, 0, 3, 1, 4).unbind(0)  # each [B, H, N, D]
        scores = q @ k.transpose(-2, -1) / math.sqrt(self.head_dim)  # [B, H, N, N]
        scores = scores.masked_fill(~mask[:, None, None, :], -math.inf)
        out = scores.softmax(dim=-1) @ v  # [B, H, N, D]
        out = out.transpose(1, 2).reshape(b, n, c)  # [B, N, C]
        return self.proj(out)
