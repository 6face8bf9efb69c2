"""Where the shipped models are: the trained policies (`<dir>/<scenario>/policy.pt`, its ONNX
graph beside it) and the learned predictor (`<dir>/predictor.pt`).

One function finds the folder, for a checkout (or an editable install) and for an installed
package alike: `$PADAI_MODELS_DIR` when set, else the `models/` folder of the repository this
package lies in, else the copy an installed package carries (`<prefix>/share/padai/models`,
pyproject's data files).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

MODELS_ENV = 'PADAI_MODELS_DIR'


def models_dir() -> Path:
    """The folder of the shipped models (see the module docstring); it may be missing."""
    if os.environ.get(MODELS_ENV):
        return Path(os.environ[MODELS_ENV])
    repo = Path(__file__).resolve().parents[2]
    if (repo / 'pyproject.toml').is_file() and (repo / 'models').is_dir():
        return repo / 'models'
    return Path(sys.prefix) / 'share' / 'padai' / 'models'


def shipped_policy(scenario: str) -> Path | None:
    """The shipped policy of a scenario (by its name), or None where there is none."""
    path = models_dir() / scenario / 'policy.pt'
    return path if path.is_file() else None


def shipped_predictor() -> Path | None:
    """The shipped learned predictor, or None where there is none."""
    path = models_dir() / 'predictor.pt'
    return path if path.is_file() else None
