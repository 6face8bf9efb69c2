"""Running observation normalisation, kept as module buffers so that it travels with the
weights (state_dict, checkpoint, export) and the planner normalises exactly as training did."""

from __future__ import annotations

from typing import Iterable, Mapping, Sequence

import torch
from torch import nn

# Keys that can be normalised and, for the padded ones, the masks that select their real rows.
NORMALISABLE = {'ego_state': (), 'vectors': ('vector_mask', 'polyline_mask')}


class RunningMeanStd(nn.Module):
    """Mean and variance of a stream of [N, D] batches (Chan et al.'s parallel update), in
    float64."""

    def __init__(self, dim: int):
        super().__init__()
        self.register_buffer('mean', torch.zeros(dim, dtype=torch.float64))
        self.register_buffer('var', torch.ones(dim, dtype=torch.float64))
        self.register_buffer('count', torch.tensor(1e-4, dtype=torch.float64))

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        """Fold in a batch x [N, D]."""
        if x.shape[0] == 0:
            return
        x = x.double()
        b_mean, b_var, b_count = x.mean(0), x.var(0, unbiased=False), x.shape[0]
        delta, total = b_mean - self.mean, self.count + b_count
        m2 = self.var * self.count + b_var * b_count + delta ** 2 * self.count * b_count / total
        self.mean += delta * b_count / total
        self.var.copy_(m2 / total)
        self.count.copy_(total)


class ObsNormalizer(nn.Module):
    """(x - mean) / sqrt(var + eps), clipped to +-`clip`, per feature of each chosen key.

    `vectors` [B, P, V, F] are normalised per feature F over the real vectors only (padding
    stays 0); `ego_state` [B, E] per element. Other keys pass through. With no keys this is
    the identity (and has no statistics).
    """

    def __init__(self, obs_shapes: Mapping[str, Sequence[int]],
                 keys: Iterable[str] = ('ego_state',), clip: float = 10.0, eps: float = 1e-8):
        super().__init__()
        unknown = [k for k in keys if k not in NORMALISABLE]
        if unknown:
            raise ValueError(f'cannot normalise observation keys {unknown}; '
                             f'normalisable: {sorted(NORMALISABLE)}')
        self.clip, self.eps = clip, eps
        self.stats = nn.ModuleDict({k: RunningMeanStd(int(obs_shapes[k][-1]))
                                    for k in keys if k in obs_shapes})

    def _rows(self, key: str, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        x = obs[key]
        if key == 'vectors':
            mask = obs['vector_mask'].bool() & obs['polyline_mask'].bool().unsqueeze(-1)
            return x[mask]  # [M, F]
        return x.reshape(-1, x.shape[-1])  # [N, D]

    @torch.no_grad()
    def update(self, obs: Mapping[str, torch.Tensor]) -> None:
        """Fold a batch of observations into the statistics."""
        for key, rms in self.stats.items():
            rms.update(self._rows(key, obs))

    def forward(self, obs: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """The observation with the chosen keys normalised (a new dict; inputs untouched)."""
        out = dict(obs)
        for key, rms in self.stats.items():
            x = obs[key]
            std = torch.sqrt(rms.var + self.eps).to(x.dtype)
            y = ((x - rms.mean.to(x.dtype)) / std).clamp(-self.clip, self.clip)
            if key == 'vectors':
                mask = obs['vector_mask'].bool() & obs['polyline_mask'].bool().unsqueeze(-1)
                y = y * mask.unsqueeze(-1).to(x.dtype)
            out[key] = y
        return out
