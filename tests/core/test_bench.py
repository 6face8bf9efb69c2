"""`padai bench`'s parts run on the current simulator and environment (a tiny size of each)."""

from padai.tools import bench
from padai.world.scenario import load_scenario


def test_simulator_and_environment_benches_run(capsys):
    row = bench.bench_scenario(load_scenario('crossroad'), ('none', 'both'), 1)
    assert row['steps'] > 0 and row['steps_per_s'] > 0 and row['vis_p99_ms'] > 0
    four = bench.bench_scenario(bench.crossroad_four_agents(), ('four',), 1)
    assert four['mean_agents'] > row['mean_agents']
    bench.bench_env(2)
    out = capsys.readouterr().out
    assert all(f'{name} ' in out for name in ('overtake', 't_intersection', 'crossroad')), out
