"""The command line and the core's independence from ROS."""

import subprocess
import sys

from padai.tools.cli import main


def test_scenarios_lists_modes(capsys):
    assert main(['scenarios']) == 0
    out = capsys.readouterr().out
    assert 'overtake' in out and 'several' in out and 'both' in out


def test_bad_arguments_exit_2_with_a_message(capsys):
    assert main(['simulate', '--scenario', 'overtake', '--mode', 'bogus']) == 2
    assert "unknown mode 'bogus'" in capsys.readouterr().err
    assert main(['simulate', '--scenario', 'motorway']) == 2
    assert 'unknown scenario' in capsys.readouterr().err
    assert main(['simulate', '--scenario', 'overtake', '--planner', 'magic']) == 2
    proc = subprocess.run([sys.executable, '-m', 'padai.tools.cli', 'render', '--seed', 'x'],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and 'usage' in proc.stderr


def test_simulate_and_render(tmp_path, capsys):
    assert main(['simulate', '--scenario', 'crossroad', '--mode', 'none', '--seed', '1']) == 0
    assert 'success' in capsys.readouterr().out
    out = tmp_path / 'scene.png'
    assert main(['render', '--scenario', 'crossroad', '--mode', 'both', '--seed', '1',
                 '--time', '6', '-o', str(out)]) == 0
    assert out.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_core_imports_no_ros_or_rerun():
    code = ('import sys, padai.tools.cli, padai.sim.simulator, padai.tools.render, '
            'padai.tools.demo, padai.evaluation.rollout;'
            'bad = [m for m in sys.modules if m.split(".")[0] in '
            '("rclpy", "rerun", "padai_msgs", "matplotlib")];'
            'print(bad); sys.exit(1 if bad else 0)')
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
