"""The package's floors (pyproject.toml [tool.importlinter]): each layer imports only the
ones below it, and no module imports another in a cycle."""
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import ROOT


def test_layers_import_only_downward():
    exe = shutil.which("lint-imports", path=str(Path(sys.executable).parent))
    if exe is None:
        pytest.fail("lint-imports (import-linter) is not installed: pip install -e '.[test]'")
    done = subprocess.run([exe, "--config", str(ROOT / "pyproject.toml")], cwd=ROOT,
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-2000:]


def test_no_module_imports_another_in_a_cycle():
    """Inside a floor too: a cycle between two modules is a boundary in the wrong place."""
    import grimp  # import-linter's own import graph
    graph = grimp.build_graph("liggghts_oedo")
    modules = sorted(graph.modules)
    index, low, stack, on, cycles = {}, {}, [], set(), []

    def visit(m):   # Tarjan's strongly connected components
        index[m] = low[m] = len(index)
        stack.append(m)
        on.add(m)
        for n in graph.find_modules_directly_imported_by(m):
            if n not in index:
                visit(n)
                low[m] = min(low[m], low[n])
            elif n in on:
                low[m] = min(low[m], index[n])
        if low[m] == index[m]:
            comp = []
            while True:
                n = stack.pop()
                on.discard(n)
                comp.append(n)
                if n == m:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for m in modules:
        if m not in index:
            visit(m)
    assert not cycles, f"import cycles: {cycles}"
