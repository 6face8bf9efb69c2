"""The exported policy in onnxruntime, without torch: what a deployed planner runs.

`padai.model.export` writes the graph (it needs torch); this module only runs it. The graph's
metadata holds `padai_checkpoint_sha256` (of the checkpoint it was exported from), the input
order, and the checkpoint's environment settings and observation shapes, so a planner whose
checkpoint has a fresh graph beside it (`fresh_onnx_policy`) starts without loading torch
(about 2 s of a node's start-up here).
"""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path
from typing import Mapping

import numpy as np

OUTPUTS = ('action_mean', 'value')
SHA_KEY = 'padai_checkpoint_sha256'
ENV_KEY = 'padai_env'  # the checkpoint's `env` (JSON)
SHAPES_KEY = 'padai_obs_shapes'  # the checkpoint's `obs_shapes` (JSON)


def file_sha256(path: Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


class OnnxPolicy:
    """A checkpoint's policy in onnxruntime, on one thread (intra- and inter-op)."""

    backend = 'onnx'

    def __init__(self, path: Path):
        import onnxruntime as ort

        options = ort.SessionOptions()
        options.intra_op_num_threads = 1
        options.inter_op_num_threads = 1
        t0 = time.perf_counter()
        self.session = ort.InferenceSession(str(path), options,
                                            providers=['CPUExecutionProvider'])
        self.startup_s = time.perf_counter() - t0  # session creation [s]
        self.metadata = dict(self.session.get_modelmeta().custom_metadata_map)
        self.inputs = [i.name for i in self.session.get_inputs()]

    def __call__(self, obs: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Batched raw observation arrays -> (action mean [B, A], value [B]), float32."""
        mean, value = self.session.run(list(OUTPUTS), {k: obs[k] for k in self.inputs})
        return mean, value


def onnx_beside(checkpoint: Path) -> tuple[OnnxPolicy | None, str]:
    """The graph beside `checkpoint` (suffix .onnx) if it was exported from this very file (its
    `padai_checkpoint_sha256`), else None and why not (missing, stale). onnxruntime's errors on
    a broken file propagate."""
    checkpoint = Path(checkpoint)
    beside = checkpoint.with_suffix('.onnx')
    if not beside.exists():
        return None, f'no {beside}'
    policy = OnnxPolicy(beside)
    if policy.metadata.get(SHA_KEY) == file_sha256(checkpoint):
        return policy, ''
    return None, f'{beside} was not exported from {checkpoint} (stale)'


def fresh_onnx_policy(checkpoint: Path) -> tuple[OnnxPolicy, dict] | None:
    """`onnx_beside` and the checkpoint's `env` and `obs_shapes` from the graph's metadata,
    where its exporter stored them; else None (the caller then loads the checkpoint itself)."""
    try:
        policy, _ = onnx_beside(checkpoint)
    except Exception:  # a broken file or no onnxruntime: the slow path says what is wrong
        return None
    if policy is None or not {ENV_KEY, SHAPES_KEY} <= set(policy.metadata):
        return None
    try:
        return policy, {'env': json.loads(policy.metadata[ENV_KEY]),
                        'obs_shapes': json.loads(policy.metadata[SHAPES_KEY])}
    except ValueError:
        return None
