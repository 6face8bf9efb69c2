"""The trained policy outside training: an ONNX graph of it, and the two backends that run a
checkpoint's deterministic policy (onnxruntime and torch) behind one call.

    padai export --checkpoint runs/overtake/best.pt -o runs/overtake/best.onnx

The graph is `PolicyGraph`: the checkpoint's observation normalisation (`ObsNormalizer`, its
statistics as constants) followed by the actor-critic. Inputs are the raw observation arrays of
`PadaiEnv`, named by their keys in `obs_shapes` order (vector observation: `vectors` [B, P, V, F]
float32, `vector_mask` [B, P, V] bool, `polyline_type` [B, P] int64, `polyline_mask` [B, P]
bool, `ego_state` [B, E] float32), with a dynamic batch axis B; outputs are `action_mean`
[B, A], the Gaussian's tanh-squashed mean in (-1, 1) (what a deterministic evaluation executes),
and `value` [B]. The output names differ from every parameter name: onnxruntime refuses a model
whose output shares its name with an initializer (e.g. `log_std`).

Exporter: `torch.onnx.export`'s default in torch 2.13, the torch.export-based ("dynamo") one,
opset 20; it needs the `onnx` and `onnxscript` packages (the deprecated TorchScript exporter,
`dynamo=False`, still exists and needs `onnx` alone). The VectorNet subgraph packs the polylines
that have a valid vector (`nonzero`, a data-dependent size); torch.export keeps that size
symbolic, so the graph runs the packing itself (NonZero, GatherND, ScatterND) and serves any
number of valid polylines (tested against torch on observations with different counts).

The model's metadata holds `padai_checkpoint_sha256` (of the checkpoint file it was exported
from) and `padai_inputs` (the input order), so that a stale graph next to a retrained
checkpoint is noticed (`load_policy`), and the checkpoint's `env` and `obs_shapes`, so that a
planner starts from a fresh graph without torch (`padai.onnx_policy`, which also runs
it).
"""

from __future__ import annotations

import json
import logging
import tempfile
import time
import warnings
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import torch
from torch import nn

from padai.onnx_policy import (ENV_KEY, file_sha256, onnx_beside, OnnxPolicy, OUTPUTS,
                               SHA_KEY, SHAPES_KEY)
from padai.model import ActorCritic, ObsNormalizer
from padai.model.checkpoint import check_policy, load_checkpoint, policy_from_checkpoint

OPSET = 20
BACKENDS = ('onnx', 'torch')


class PolicyGraph(nn.Module):
    """Normalisation and the actor-critic as one module of positional array inputs (keys in
    `keys` order) -> (action_mean [B, A], value [B])."""

    def __init__(self, agent: ActorCritic, normalizer: ObsNormalizer, keys: Sequence[str]):
        super().__init__()
        self.agent, self.normalizer, self.keys = agent, normalizer, tuple(keys)

    def forward(self, *inputs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Raw observation tensors, batched, in `keys` order -> (action mean, value)."""
        mean, _, value = self.agent(self.normalizer(dict(zip(self.keys, inputs))))
        return mean, value


def example_inputs(obs_shapes: Mapping[str, Sequence[int]], batch: int = 3,
                   seed: int = 0) -> dict[str, np.ndarray]:
    """A synthetic observation batch (batch >= 2, so that the exporter does not freeze the batch
    size to 1) whose elements have different numbers of valid polylines and vectors."""
    rng = np.random.default_rng(seed)
    out = {}
    for key, shape in obs_shapes.items():
        shape = (batch, *shape)
        if key == 'vectors':
            out[key] = rng.normal(size=shape).astype(np.float32)
        elif key in ('vector_mask', 'polyline_mask', 'polyline_type'):
            p = shape[1]
            n_valid = [min(p, 2 + 3 * b) for b in range(batch)]  # polylines per element
            valid = np.arange(p)[None, :] < np.array(n_valid)[:, None]  # [B, P]
            if key == 'vector_mask':
                v = shape[2]
                lengths = rng.integers(1, v + 1, size=(batch, p))
                out[key] = valid[:, :, None] & (np.arange(v) < lengths[:, :, None])
            elif key == 'polyline_mask':
                out[key] = valid
            else:
                out[key] = np.where(valid, 1 + np.arange(p)[None, :] % 4, 0).astype(np.int64)
        else:
            out[key] = rng.normal(size=shape).astype(np.float32)
    return out


def export_onnx(checkpoint: Path, out: Path, opset: int = OPSET) -> Path:
    """Export a checkpoint's deterministic policy (normalisation included) to `out` (one file,
    weights inside); returns the path."""
    checkpoint, out = Path(checkpoint), Path(out)
    ckpt = load_checkpoint(checkpoint)
    agent, normalizer = policy_from_checkpoint(ckpt, checkpoint)
    shapes = {k: tuple(v) for k, v in ckpt['obs_shapes'].items()}
    keys = tuple(shapes)
    graph = PolicyGraph(agent, normalizer, keys).eval()
    example = example_inputs(shapes)
    args = tuple(torch.from_numpy(example[k]) for k in keys)
    batch = torch.export.Dim('batch')
    # The exporter's notes (deprecations, torchvision ops it skips) are no news to the user.
    registry_log = logging.getLogger('torch.onnx._internal.exporter._registration')
    level = registry_log.level
    registry_log.setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')
            program = torch.onnx.export(
                graph, args, None, input_names=list(keys), output_names=list(OUTPUTS),
                dynamic_shapes=(tuple({0: batch} for _ in keys),), opset_version=opset,
                dynamo=True, verbose=False)
    finally:
        registry_log.setLevel(level)
    program.model.metadata_props[SHA_KEY] = file_sha256(checkpoint)
    program.model.metadata_props['padai_inputs'] = ','.join(keys)
    # What a planner needs besides the graph, so that it can start without torch.
    program.model.metadata_props[ENV_KEY] = json.dumps(ckpt['env'])
    program.model.metadata_props[SHAPES_KEY] = json.dumps(ckpt['obs_shapes'])
    out.parent.mkdir(parents=True, exist_ok=True)
    program.save(out, external_data=False)
    return out


class TorchPolicy:
    """A checkpoint's policy in torch (the threads torch is set to), as training evaluates it:
    normalise, then the actor's mean."""

    backend = 'torch'

    def __init__(self, ckpt: dict | Path, file: str | Path = 'checkpoint'):
        t0 = time.perf_counter()
        self.agent, self.normalizer = policy_from_checkpoint(ckpt, file)
        self.startup_s = time.perf_counter() - t0

    @torch.no_grad()
    def __call__(self, obs: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Batched raw observation arrays -> (action mean [B, A], value [B]), float32."""
        from padai.model import obs_to_torch

        out = self.agent.act(self.normalizer(obs_to_torch(obs)), deterministic=True)
        return out.action.numpy(), out.value.numpy()


def load_policy(checkpoint: Path, backend: str = 'onnx',
                ckpt: dict | None = None) -> OnnxPolicy | TorchPolicy:
    """The policy of `checkpoint` on a backend.

    'onnx' runs the graph next to the checkpoint (same name, suffix .onnx) when it was exported
    from this very file (its `padai_checkpoint_sha256`); when it is missing or stale, the policy
    is exported on the fly into a temporary folder (seconds; `padai export` saves it for next
    time), and if that cannot be done (onnxruntime or the exporter not installed, an export
    error) it falls back to torch; each with a warning. `ckpt`: the loaded checkpoint, if the
    caller has it already.
    """
    if backend not in BACKENDS:
        raise ValueError(f'backend: expected one of {", ".join(BACKENDS)}, got {backend!r}')
    checkpoint = Path(checkpoint)
    if ckpt is None:
        ckpt = load_checkpoint(checkpoint)
    check_policy(ckpt, checkpoint)  # a bad checkpoint is refused, not exported and fallen back
    if backend == 'torch':
        return TorchPolicy(ckpt, checkpoint)
    try:
        policy, why = onnx_beside(checkpoint)
        if policy is not None:
            return policy
        beside = checkpoint.with_suffix('.onnx')
        warnings.warn(f'{why}: exporting the policy to ONNX on the fly (run padai export '
                      f'--checkpoint {checkpoint} -o {beside} to keep it)', stacklevel=2)
        with tempfile.TemporaryDirectory(prefix='padai-onnx-') as tmp:
            # The session holds the model in memory; the file may go with the folder.
            return OnnxPolicy(export_onnx(checkpoint, Path(tmp) / 'policy.onnx'))
    except Exception as err:  # any failure of the optional backend falls back
        warnings.warn(f'ONNX backend unavailable ({type(err).__name__}: {err}); running the '
                      f'policy in torch', stacklevel=2)
        return TorchPolicy(ckpt, checkpoint)
