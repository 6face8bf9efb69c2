"""The files of a training run in its --out folder, each named once here: what `ppo.train` and
`padai train` write, and which of them a folder holds (`padai train` refuses a folder that
holds a run, and --overwrite deletes these files and no others).

    config.json              the resolved settings (padai train)
    scalars.csv, tb/         scalars as CSV and TensorBoard event files (train_log.ScalarLog)
    last.pt, best.pt         checkpoints at the end and at the best evaluation
    checkpoints/step_<global step, 9 digits>.pt   numbered checkpoints
    training_curve.png       the curves of scalars.csv
    rllib/                   RLlib's own checkpoint of the last state (--engine rllib)
"""

from __future__ import annotations

from pathlib import Path

from padai.learning.train_log import log_files

CONFIG_JSON = 'config.json'
LAST_CHECKPOINT = 'last.pt'
BEST_CHECKPOINT = 'best.pt'
CHECKPOINT_DIR = 'checkpoints'
CURVE_PNG = 'training_curve.png'
RLLIB_CHECKPOINT = 'rllib'


def step_checkpoint(out_dir: Path, step: int) -> Path:
    """Where the numbered checkpoint of environment step `step` goes."""
    return Path(out_dir) / CHECKPOINT_DIR / f'step_{step:09d}.pt'


def run_files(out_dir: Path) -> list[Path]:
    """The files of a run (the table above) that are in `out_dir`, with the temporary files of
    an interrupted checkpoint write (`checkpoint.save_checkpoint`'s `*.pt.tmp`)."""
    out_dir = Path(out_dir)
    named = [out_dir / n for n in (CONFIG_JSON, LAST_CHECKPOINT, BEST_CHECKPOINT, CURVE_PNG)]
    temporary = [out_dir / f'{n}.tmp' for n in (LAST_CHECKPOINT, BEST_CHECKPOINT)]
    numbered = sorted((out_dir / CHECKPOINT_DIR).glob('step_*.pt*'))
    rllib = sorted(f for f in (out_dir / RLLIB_CHECKPOINT).rglob('*') if f.is_file())
    return ([f for f in named + temporary if f.is_file()] + log_files(out_dir) + numbered
            + rllib)
