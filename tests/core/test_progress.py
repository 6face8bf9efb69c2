"""padai.progress: a tqdm bar on a terminal only; off one, plain lines at the asked cadence."""

import io
import re

from padai import progress
from padai.progress import Progress


class Tty(io.StringIO):
    def isatty(self):
        return True


def test_bar_only_on_a_terminal(monkeypatch):
    monkeypatch.setattr(progress, 'REFRESH_S', 0.0)  # draw at every update
    quiet = io.StringIO()
    bar = Progress(3, 'eval', 'episode', stream=quiet)
    bar.update(3, 'success 100%')
    bar.close()
    assert quiet.getvalue() == ''  # no bar, and no lines unless asked for

    tty = Tty()
    bar = Progress(4, 'eval', 'episode', stream=tty, log_every_s=0)
    bar.update(4, 'success 50%')
    drawn = tty.getvalue()
    assert '4/4' in drawn and 'episode/s' in drawn and 'success 50%' in drawn
    bar.close()
    assert tty.getvalue().endswith('\r')  # wiped, for what is printed next
    assert '\n' not in tty.getvalue()  # drawn in place, no plain lines on a terminal


def test_lines_off_a_terminal_at_the_asked_cadence():
    log = io.StringIO()
    bar = Progress(96, 'train crossroad', 'step', stream=log, log_every_s=0, initial=32)
    bar.tick(48)  # the bar's moves between updates write nothing
    assert log.getvalue() == ''
    bar.update(64, '3 episodes, success 33%')
    bar.update(96, '5 episodes, success 40%')
    bar.close()  # the last state is written already
    lines = log.getvalue().splitlines()
    assert len(lines) == 2
    pattern = (r'train crossroad: (\d+)/96 steps \((\d+)%\), [\d.]+ steps/s, \d+:\d\d:\d\d '
               r'elapsed, (\d+:\d\d:\d\d|\?) left; (\d) episodes, success (\d+)%')
    got = [re.fullmatch(pattern, line) for line in lines]
    assert all(got), lines
    assert [m.group(1, 2, 4, 5) for m in got] == [('64', '67', '3', '33'),
                                                  ('96', '100', '5', '40')]

    log = io.StringIO()
    bar = Progress(10, 'eval', 'episode', stream=log, log_every_s=3600)
    for done in range(1, 10):
        bar.update(done)  # the first writes a line, the others fall within the hour
    bar.close()  # writes the state not yet written
    bar.close()
    assert [line.split(' episodes')[0] for line in log.getvalue().splitlines()] == [
        'eval: 1/10', 'eval: 9/10']
