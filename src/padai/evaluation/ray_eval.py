"""`padai eval --ray`: the episodes of an evaluation spread over the actors of a Ray cluster,
with the runs of a serial evaluation (`evaluate.run_one` on the same jobs; only the timings
differ).

Each actor builds its own simulator and planner once, as a `--workers` process does. The
scenario file and the planner's checkpoint (with the ONNX graph beside it, where there is one)
travel to the actors as bytes through Ray's object store, so a cluster's nodes need padai
installed but not this machine's files.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Callable

from padai.ray_cluster import require, start_ray


def _files_of(scenario_file: str, checkpoint: str | None) -> tuple[dict[str, bytes],
                                                                   str | None]:
    """The files an actor needs, by name (the scenario, the checkpoint and its .onnx), and the
    checkpoint's name among them (None without one)."""
    files = {'scenario.yaml': Path(scenario_file).read_bytes()}
    if checkpoint is None:
        return files, None
    path = Path(checkpoint)
    name = 'policy' + path.suffix
    files[name] = path.read_bytes()
    onnx = path.with_suffix('.onnx')
    if path.suffix != '.onnx' and onnx.is_file():
        files['policy.onnx'] = onnx.read_bytes()
    return files, name


class EpisodeRunner:
    """A Ray actor's simulator and planner, from the shipped files (`_files_of`)."""

    def __init__(self, files: dict[str, bytes], planner: str, checkpoint: str | None,
                 gate: bool):
        from padai.evaluation.evaluate import build_planner
        from padai.sim.simulator import Simulator
        from padai.world.scenario import load_scenario

        self._dir = tempfile.TemporaryDirectory(prefix='padai-eval-')
        folder = Path(self._dir.name)
        for name, data in files.items():
            (folder / name).write_bytes(data)
        self.sim = Simulator(load_scenario(folder / 'scenario.yaml'))
        self.planner = build_planner(planner, None if checkpoint is None
                                     else str(folder / checkpoint), gate)

    def run(self, job: tuple[int, str, int]) -> tuple[dict, list[float]]:
        from padai.evaluation.evaluate import run_one

        return run_one(self.sim, self.planner, *job)


def run_on_ray(scenario_file: str, planner: str, checkpoint: str | None, gate: bool,
               jobs: list[tuple[int, str, int]], actors: int, address: str | None,
               done: Callable[[tuple[dict, list[float]]], None]) -> None:
    """Run `jobs` on `actors` Ray actors (joining the cluster at `address`, or a local Ray),
    calling `done` with each episode's (run, plan times) as it finishes, in any order."""
    require('ray', '--ray')
    import ray
    from ray.util import ActorPool

    start_ray(address)
    files, name = _files_of(scenario_file, checkpoint)
    shipped = ray.put(files)
    runner = ray.remote(num_cpus=1)(EpisodeRunner)
    pool = ActorPool([runner.remote(shipped, planner, name, gate) for _ in range(actors)])
    for result in pool.map_unordered(lambda actor, job: actor.run.remote(job), jobs):
        done(result)
