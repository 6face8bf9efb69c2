"""The core's tree follows the data flow: a lower layer never imports a higher one (at module
level or inside a function), and the deployed planner never loads the training environment."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import padai

# Lowest first; modules of one layer may import each other.
LAYERS = (
    ('padai.config', 'padai.onnx_policy', 'padai.options', 'padai.progress',
     'padai.ray_cluster', 'padai.shipped', 'padai.types'),
    ('padai.world',),
    ('padai.perception',),
    ('padai.model',),
    ('padai.prediction',),
    ('padai.decision',),
    ('padai.sim',),
    ('padai.planners',),
    ('padai.evaluation',),
    ('padai.learning',),
    ('padai.tools',),
)
ROOT = Path(padai.__file__).parent


def layer_of(module: str) -> int:
    for i, names in enumerate(LAYERS):
        if any(module == n or module.startswith(n + '.') for n in names):
            return i
    raise AssertionError(f'{module}: in no layer of LAYERS (add it where it belongs)')


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix('').parts
    return '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)


def _runtime_nodes(tree: ast.AST):
    """Every node but those under `if TYPE_CHECKING:` (annotations only, never run)."""
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, ast.If) and getattr(node.test, 'id', '') == 'TYPE_CHECKING':
            continue
        yield node
        yield from _runtime_nodes(node)


def padai_imports(path: Path) -> list[tuple[int, str]]:
    out = []
    for node in _runtime_nodes(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and not node.level and node.module:
            mods = ([f'padai.{a.name}' for a in node.names] if node.module == 'padai'
                    else [node.module])
        elif isinstance(node, ast.Import):
            mods = [a.name for a in node.names]
        else:
            continue
        out += [(node.lineno, m) for m in mods if m.startswith('padai.')]
    return out


MODULES = sorted(p for p in ROOT.rglob('*.py') if p.name != '__init__.py' or p.parent != ROOT)


@pytest.mark.parametrize('path', MODULES, ids=lambda p: module_name(p))
def test_no_module_imports_a_higher_layer(path):
    me = module_name(path)
    mine = layer_of(me)
    higher = [f'{path.name}:{line} imports {m} ({LAYERS[layer_of(m)][0]} is above '
              f'{LAYERS[mine][0]})' for line, m in padai_imports(path) if layer_of(m) > mine]
    assert not higher, '\n'.join(higher)


def test_every_subpackage_is_in_a_layer():
    for path in ROOT.iterdir():
        if path.is_dir() and (path / '__init__.py').exists():
            layer_of(f'padai.{path.name}')


def test_the_deployed_planner_never_loads_the_training_environment():
    code = ('import sys; import padai.planners, padai.planners.padai_planner; '
            'import padai.planners.padai_planner as pp; '
            "from padai.shipped import shipped_policy; "
            "pp.PadaiPlanner(str(shipped_policy('crossroad')), backend='torch'); "
            "bad = [m for m in ('padai.learning.env', 'gymnasium', 'padai.sim.simulator') "
            'if m in sys.modules]; print(bad); sys.exit(1 if bad else 0)')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
