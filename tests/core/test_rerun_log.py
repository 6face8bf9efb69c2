"""Rerun logging: in-process episodes of every scenario saved as .rrd and read back."""

import shutil
import subprocess
from pathlib import Path

import pytest

from padai.planners import make_planner
from padai.sim.simulator import Simulator
from padai.tools import rerun_log as rl
from padai.tools.cli import main
from padai.world.scenario import load_scenario

# Scenario, mode with hidden agents, seed, planner, and how long to log [s].
EPISODES = [('overtake', 'late', 1, 'emp', 2.5),
            ('t_intersection', 'early', 1, 'padai', 6.5),
            ('crossroad', 'both', 1, 'constant_speed', 6.0)]

STATIC = ['/world/map/centerlines', '/world/map/edges', '/world/buildings']
TIMED = ['/world/ego', '/world/agents/observed', '/world/agents/hidden',
         '/world/visibility/area', '/world/visibility/boundary', '/world/predictions',
         '/world/plan/chosen', '/decision/rss', '/decision/episode', '/series/speed/ego',
         '/series/speed/target', '/series/plan_time/ms']
REPO = Path(__file__).resolve().parents[2]


def planner_of(name):
    if name == 'padai':
        return make_planner('padai', str(REPO / 'models/t_intersection/policy.pt'))
    return make_planner(name)


@pytest.fixture(scope='module', params=EPISODES, ids=[e[0] for e in EPISODES])
def logged(request, tmp_path_factory):
    """(record, entities read back from the .rrd, path) of one logged episode."""
    scenario, mode, seed, planner, until_s = request.param
    path = tmp_path_factory.mktemp('rrd') / f'{scenario}.rrd'
    sim = Simulator(load_scenario(scenario))
    rec, viewer = rl.open_recording(rl.RerunSink('save', path=str(path)), rl.blueprint(sim.road))
    assert viewer is None
    record = rl.log_episode(rec, sim, planner_of(planner), mode, seed, until_s=until_s)
    rec.flush()
    rec.disconnect()
    return record, rl.read_rrd(path), path, planner


def test_entities_are_there_static_map_and_timed_streams(logged):
    record, entities, _, _ = logged
    for path in STATIC:
        assert path in entities, path
        assert all('sim_time' not in b.schema.names for b in entities[path]), path
    for path in TIMED:
        assert path in entities, path
    ego_times = sorted(rl.column(entities['/world/ego'], 'sim_time'))
    assert len(ego_times) == len(record.steps)
    assert ego_times[-1].total_seconds() == pytest.approx(record.steps[-1].t_s)


def test_hidden_agents_are_logged_apart_from_observed_ones(logged):
    """At every step the hidden entity holds exactly the ground-truth agents the ego does not
    see (red wireframes labelled 'hidden'), the observed one exactly those it sees."""
    record, entities, _, _ = logged
    truth = {round(st.t_s, 3): st for st in record.steps}
    n_hidden = 0
    for kind in ('observed', 'hidden'):
        batches = entities[f'/world/agents/{kind}']
        times = rl.column(batches, 'sim_time')
        labels = rl.column(batches, 'Boxes3D:labels')
        assert len(times) == len(record.steps)
        for t, names in zip(times, labels):
            st = truth[round(t.total_seconds(), 3)]
            mask = st.observed if kind == 'observed' else ~st.observed
            ids = sorted(str(i) for i in st.agent_ids[mask])
            assert sorted(n.split()[0] for n in names or []) == ids
            assert all(n.endswith('hidden') == (kind == 'hidden') for n in names or [])
            n_hidden += len(names or []) if kind == 'hidden' else 0
        fill = rl.column(batches, 'Boxes3D:fill_mode')
        assert {f[0] for f in fill if f} == {3 if kind == 'observed' else 1}  # Solid, wireframe
    assert n_hidden > 0  # each chosen episode has a hidden agent while logged


def test_rrd_verifies_with_the_cli(logged):
    exe = shutil.which('rerun')
    if exe is None:
        pytest.skip('no rerun executable on PATH')
    _, _, path, _ = logged
    done = subprocess.run([exe, 'rrd', 'verify', str(path)], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0, done.stderr


def test_candidates_and_verdicts_are_the_planners_own(logged):
    """Pad-AI logs the primitive its policy proposed and the mechanism's verdict at every plan
    call; planners that do not check RSS log no verdict and no candidates."""
    record, entities, _, planner = logged
    texts = [t[0] for t in rl.column(entities['/decision/rss'], 'TextLog:text')]
    assert len(texts) == len(record.steps) - 1  # one per plan call
    if planner == 'padai':
        assert all(t.startswith(('RSS safe', 'RSS UNSAFE')) for t in texts)
        strips = rl.column(entities['/world/plan/candidates'], 'LineStrips3D:strips')
        assert [len(s) for s in strips] == [1] * len(texts)
        assert '/series/rss/safe' in entities
    else:
        assert all(t.startswith('RSS not checked') for t in texts)
        assert '/world/plan/candidates' not in entities


def test_padai_rerun_command_writes_an_rrd(tmp_path):
    out = tmp_path / 'sub' / 'run.rrd'
    assert main(['rerun', '--scenario', 'crossroad', '--mode', 'left', '--until', '0.5',
                 '--save', str(out)]) == 0
    assert '/world/ego' in rl.read_rrd(out)


def test_sink_rejects_a_bad_mode_naming_the_field():
    with pytest.raises(ValueError, match='mode'):
        rl.RerunSink('show')
