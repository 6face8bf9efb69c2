"""The README's Rerun screenshots, docs/images/rerun_<scenario>.png, from in-process episodes.

    python scripts/rerun_screenshots.py [--out docs/images] [--rrd-dir build/rerun]

Each episode is logged with `padai rerun` (in-process, `padai.tools.cli.main`) to an .rrd up to
a moment with an agent the ego cannot see yet. A headless native viewer (no window, no display:
Vulkan in software, Mesa's lavapipe, `apt-get install mesa-vulkan-drivers`), listening on
127.0.0.1 only, opens the file, and once it has had time to load it writes a screenshot of its
last frame (`ViewerClient.save_screenshot`; the CLI's `--screenshot-to` shoots before a loaded
machine has read the file). RUST_LOG=error keeps the viewer's notifications out of the picture.
"""

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

from padai.shipped import shipped_policy
from padai.tools import rerun_log
from padai.tools.cli import main as padai

ROOT = Path(__file__).resolve().parents[1]
# scenario, mode, seed, planner, until [s], camera (x, y, height [m]) or None to follow the ego
# The Pad-AI planner with each scenario's shipped policy, as `make demo` runs it.
EPISODES = [('overtake', 'late', 1, 'padai', 6.0, None),
            ('t_intersection', 'early', 1, 'padai', 6.0, (-10.0, -10.0, 90.0)),
            ('crossroad', 'both', 1, 'padai', 7.0, None)]
URL = 'rerun+http://127.0.0.1:{port}/proxy'


def screenshot(rrd: Path, png: Path, port: int, load_s: float) -> None:
    """Open `rrd` in a headless viewer and save its picture to `png`."""
    from rerun.experimental import ViewerClient

    url = URL.format(port=port)
    viewer = rerun_log.spawn_viewer(url, extra_args=['--headless', '--window-size', '1600x900'],
                                    env={**os.environ, 'RUST_LOG': 'error'},
                                    stderr=subprocess.DEVNULL)
    try:
        client = ViewerClient.connect(url)
        client.open(str(rrd.resolve()))
        time.sleep(load_s)
        png.parent.mkdir(parents=True, exist_ok=True)
        client.save_screenshot(str(png.resolve()))
    finally:
        viewer.terminate()
        viewer.wait(timeout=10)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--out', type=Path, default=ROOT / 'docs' / 'images')
    p.add_argument('--rrd-dir', type=Path, default=ROOT / 'build' / 'rerun')
    p.add_argument('--port', type=int, default=9931, help='the headless viewer port')
    p.add_argument('--load-s', type=float, default=4.0, help='wait this long for loading [s]')
    args = p.parse_args(argv)
    for scenario, mode, seed, planner, until_s, camera in EPISODES:
        rrd = args.rrd_dir / f'{scenario}.rrd'
        view = [] if camera is None else ['--focus', str(camera[0]), str(camera[1]),
                                          '--height', str(camera[2])]
        policy = ['--checkpoint', str(shipped_policy(scenario))] if planner == 'padai' else []
        padai(['rerun', '--scenario', scenario, '--mode', mode, '--seed', str(seed),
               '--planner', planner, *policy, '--until', str(until_s), *view,
               '--save', str(rrd)])
        png = args.out / f'rerun_{scenario}.png'
        screenshot(rrd, png, args.port, args.load_s)
        print(f'wrote {png}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
