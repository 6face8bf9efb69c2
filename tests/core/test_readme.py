"""The documentation: the README's Python example runs as written, and every relative link of
README.md and docs/*.md points at a file (or folder, or heading) of this repository."""

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PAGES = [ROOT / 'README.md', *sorted((ROOT / 'docs').glob('*.md'))]
FENCE = re.compile(r'^(```|~~~).*?^\1[ \t]*$', re.S | re.M)
LINK = re.compile(r'!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+"[^"]*")?\s*\)')
HEADING = re.compile(r'^#{1,6}[ \t]+(.+?)[ \t]*#*[ \t]*$', re.M)


def python_example(text: str) -> str:
    """The first ```python block of a Markdown text."""
    match = re.search(r'^```python[ \t]*\n(.*?)^```[ \t]*$', text, re.S | re.M)
    assert match, 'README.md has no ```python block'
    return match.group(1)


def prose(text: str) -> str:
    """A Markdown text without its fenced code blocks."""
    return FENCE.sub('', text)


def anchor(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces as hyphens."""
    text = re.sub(r'!?\[([^\]]*)\]\([^)]*\)', r'\1', heading)  # a link: its text
    return re.sub(r'[^\w\- ]', '', text.strip().lower()).replace(' ', '-')


def anchors(page: Path) -> set[str]:
    return {anchor(h) for h in HEADING.findall(prose(page.read_text(encoding='utf-8')))}


def relative_links(page: Path) -> list[str]:
    targets = LINK.findall(prose(page.read_text(encoding='utf-8')))
    return [t for t in targets if not re.match(r'[a-z][a-z0-9+.-]*:', t, re.I)]


def test_the_pages_exist():
    assert (ROOT / 'README.md').is_file()
    assert len(PAGES) > 1, 'no docs/*.md pages'


def test_readme_python_example_runs(tmp_path):
    code = python_example((ROOT / 'README.md').read_text(encoding='utf-8'))
    script = tmp_path / 'readme_example.py'
    script.write_text(code, encoding='utf-8')
    # From another folder: the example must not depend on the working directory.
    proc = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 0, f'the README example failed:\n{proc.stderr}'
    assert proc.stdout.strip(), 'the README example printed nothing'


def test_relative_links_point_into_the_repository():
    broken = []
    for page in PAGES:
        for target in relative_links(page):
            path_part, _, fragment = target.partition('#')
            dest = (page.parent / path_part).resolve() if path_part else page
            where = f'{page.relative_to(ROOT)}: {target}'
            if not dest.is_relative_to(ROOT):
                broken.append(f'{where} (outside the repository)')
            elif not dest.exists():
                broken.append(f'{where} (no such file)')
            elif fragment and dest.suffix == '.md' and fragment not in anchors(dest):
                broken.append(f'{where} (no such heading)')
    assert not broken, 'broken links:\n' + '\n'.join(broken)


def test_link_helpers():
    assert anchor('Running the stack: `padai stack up`') == 'running-the-stack-padai-stack-up'
    assert anchor('The learned policy (Pad-AI)') == 'the-learned-policy-pad-ai'
    text = '[a](docs/x.md#y) ![b](img/c.png) [web](https://rerun.io)\n```\n[d](e.md)\n```\n'
    assert LINK.findall(prose(text)) == ['docs/x.md#y', 'img/c.png', 'https://rerun.io']
    assert python_example('x\n```python\nprint(1)\n```\n') == 'print(1)\n'
