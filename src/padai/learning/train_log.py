"""Training scalars: episode bookkeeping, a CSV file and TensorBoard event files, and the
training-curve picture.

Scalars are named as CleanRL's: `charts/*` (episode returns, rates, SPS), `losses/*` (PPO's
losses and diagnostics) and `eval/*` (the deterministic policy on held-out seeds). The CSV is
long format, one row per (step, tag), so that a tag missing in some updates needs no padding
and a resumed run simply appends.
"""

from __future__ import annotations

import csv
import math
import time
from collections import defaultdict, deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

CSV_NAME = 'scalars.csv'
CSV_COLUMNS = ('step', 'wall_s', 'tag', 'value')
TB_DIR = 'tb'  # TensorBoard's event files, events.out.tfevents.*


def outcome_name(value: Any) -> str:
    """An info's `outcome` (string, or enum with a name) as a lower-case name."""
    return value.name.lower() if hasattr(value, 'name') else str(value).lower()


def step_info(infos: dict, key: str, i: int, done: bool) -> Any:
    """Env i's `key` from a vector env's step infos, None if it has none. With same-step
    autoreset the step that ended an episode keeps its info in `final_info` (the top level
    then holds the reset's)."""
    source = infos.get('final_info', {}) if done else infos
    mask = source.get(f'_{key}')
    if key not in source or (mask is not None and not mask[i]):
        return None
    return source[key][i]


@dataclass
class EpisodeStats:
    """Returns of the running episodes, how the finished ones ended, and the risky steps, from
    the infos' `outcome` (at an episode's end) and `risky` (every step) as PadaiEnv gives them."""

    num_envs: int
    returns: np.ndarray = field(init=False)
    lengths: np.ndarray = field(init=False)
    finished: list[tuple[float, int, str]] = field(default_factory=list)
    steps: int = 0
    risky_steps: int = 0
    reward_sum: float = 0.0

    def __post_init__(self):
        self.returns = np.zeros(self.num_envs)
        self.lengths = np.zeros(self.num_envs, dtype=np.int64)

    def record(self, reward: np.ndarray, terminated: np.ndarray, truncated: np.ndarray,
               infos: dict) -> None:
        """Fold in one vector-env step ([N] arrays and its infos)."""
        done = terminated | truncated
        self.returns += reward
        self.lengths += 1
        self.steps += len(reward)
        self.reward_sum += float(np.sum(reward))
        for i in range(len(reward)):
            self.risky_steps += bool(step_info(infos, 'risky', i, bool(done[i])))
            if done[i]:
                outcome = step_info(infos, 'outcome', i, True)
                name = outcome_name(outcome) if outcome is not None else (
                    'timeout' if truncated[i] else 'terminated')
                self.finished.append((float(self.returns[i]), int(self.lengths[i]), name))
                self.returns[i], self.lengths[i] = 0.0, 0

    def scalars(self) -> dict[str, float]:
        """charts/* of what was recorded since the last call, then forget it."""
        out = {'charts/reward': self.reward_sum / max(self.steps, 1),
               'charts/risky_step_rate': self.risky_steps / max(self.steps, 1)}
        if self.finished:
            ret, length, outcome = zip(*self.finished)
            out.update({'charts/episodic_return': float(np.mean(ret)),
                        'charts/episodic_length': float(np.mean(length)),
                        'charts/episodes': float(len(ret))})
            for name in ('success', 'collision', 'timeout', 'offroad'):
                out[f'charts/{name}_rate'] = sum(o == name for o in outcome) / len(outcome)
        self.finished, self.steps, self.risky_steps, self.reward_sum = [], 0, 0, 0.0
        return out


@dataclass
class RecentEpisodes:
    """How many episodes finished in all, and the success and collision rates and the mean
    return of the most recent ones (about `window`, whole PPO updates of them), from each
    update's charts/* (`EpisodeStats.scalars`: the episodes finished since the update before).
    For the progress line of `padai train`."""

    window: int = 100
    episodes: int = 0
    # One entry per update that finished episodes: (episodes, successes, collisions, return sum).
    _updates: deque[tuple[int, float, float, float]] = field(default_factory=deque,
                                                            init=False, repr=False)

    def add(self, scalars: Mapping[str, float]) -> None:
        """Fold in one update's scalars."""
        n = int(scalars.get('charts/episodes', 0))
        if n == 0:
            return
        self.episodes += n
        self._updates.append((n, n * scalars['charts/success_rate'],
                              n * scalars['charts/collision_rate'],
                              n * scalars['charts/episodic_return']))
        while sum(u[0] for u in self._updates) - self._updates[0][0] >= self.window:
            self._updates.popleft()

    def text(self) -> str:
        """'E episodes, success S%, collision C%, return R' ('-' before any episode ended)."""
        if not self._updates:
            return f'{self.episodes} episodes, success -, collision -, return -'
        n, success, collision, ret = (sum(column) for column in zip(*self._updates))
        return (f'{self.episodes} episodes, success {success / n:.0%}, collision '
                f'{collision / n:.0%}, return {ret / n:.2f}')


class ScalarLog:
    """Writes scalars to `<out_dir>/scalars.csv` and, if `tensorboard`, to `<out_dir>/tb`;
    appends to a CSV that is there, and adds an event file beside those in tb/."""

    def __init__(self, out_dir: Path, tensorboard: bool = True):
        out_dir.mkdir(parents=True, exist_ok=True)
        self.csv_path = out_dir / CSV_NAME
        new = not self.csv_path.exists()
        self._file = self.csv_path.open('a', newline='')
        self._csv = csv.writer(self._file)
        if new:
            self._csv.writerow(CSV_COLUMNS)
        self._t0 = time.monotonic()
        self._tb = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter
            self._tb = SummaryWriter(str(out_dir / TB_DIR))

    def add(self, step: int, scalars: Mapping[str, float]) -> None:
        """Record every finite scalar at environment step `step`."""
        wall = time.monotonic() - self._t0
        for tag, value in scalars.items():
            value = float(value)
            if not math.isfinite(value):
                continue
            self._csv.writerow((step, f'{wall:.3f}', tag, repr(value)))
            if self._tb is not None:
                self._tb.add_scalar(tag, value, step)
        self._file.flush()

    def close(self) -> None:
        """Flush and close both outputs (again: nothing)."""
        self._file.close()
        if self._tb is not None:
            self._tb.close()
            self._tb = None


def log_files(out_dir: Path) -> list[Path]:
    """The files a ScalarLog writes in `out_dir` that are there: the CSV and the event files."""
    out_dir = Path(out_dir)
    csv_path = out_dir / CSV_NAME
    events = sorted((out_dir / TB_DIR).glob('events.out.tfevents.*'))
    return ([csv_path] if csv_path.is_file() else []) + events


def read_scalars(csv_path: Path) -> dict[str, tuple[list[int], list[float]]]:
    """tag -> (steps, values) from a scalars CSV."""
    series: dict[str, tuple[list[int], list[float]]] = defaultdict(lambda: ([], []))
    with Path(csv_path).open(newline='') as f:
        for row in csv.DictReader(f):
            steps, values = series[row['tag']]
            steps.append(int(row['step']))
            values.append(float(row['value']))
    return dict(series)


# Panels of the training-curve figure: (title, tags drawn in it).
CURVE_PANELS = (
    ('episode return', ('charts/episodic_return', 'eval/return')),
    ('success / collision rate', ('charts/success_rate', 'charts/collision_rate',
                                  'eval/success_rate', 'eval/collision_rate')),
    ('risky-step rate', ('charts/risky_step_rate',)),
    ('losses', ('losses/value_loss', 'losses/policy_loss', 'losses/entropy')),
)


def plot_training_curve(csv_path: Path, png_path: Path) -> Path:
    """Draw the training curves of a scalars CSV into a PNG (one panel per CURVE_PANELS)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    series = read_scalars(csv_path)
    fig, axes = plt.subplots(len(CURVE_PANELS), 1, figsize=(7, 2.4 * len(CURVE_PANELS)),
                             sharex=True)
    for ax, (title, tags) in zip(axes, CURVE_PANELS):
        for tag in tags:
            if tag in series:
                steps, values = series[tag]
                style = 'o-' if tag.startswith('eval/') else '-'
                ax.plot(steps, values, style, ms=3, lw=1.2, label=tag)
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3)
        if ax.lines:
            ax.legend(fontsize=7, loc='best')
    axes[-1].set_xlabel('environment steps')
    fig.tight_layout()
    png_path = Path(png_path)
    png_path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png_path, dpi=110)
    plt.close(fig)
    return png_path
