"""The import graph of rzjax, read from the source (no import runs): no new circles, and the
library draws no command line in (the CLIs are scripts on top of it)."""

import ast
import pathlib
import runpy
import sys

import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]
PACKAGES = (("rzjax", "rzjax"), ("tasks", "rzjax.tasks"))  # folder -> package (pyproject.toml)

# Circles still there, each an item of its own: the reward wrapper and RewardZero.
KNOWN_CIRCLES = [
    # Type names only (TYPE_CHECKING) and one lazy call: the env wrapper and the span
    # calibration take the RewardZero value that builds them.
    {"rzjax.reward.calibration", "rzjax.reward.reward_zero", "rzjax.reward.wrapper"},
]
# The command lines: scripts on top of the library (rzjax.cli is what they share).
CLI_MODULES = {
    "rzjax.train_cli", "rzjax.train_flags", "rzjax.train.__main__", "rzjax.evaluate_cli",
    "rzjax.evaluate.__main__", "rzjax.clip.convert",
}
# rzjax.completion's modules top to bottom, as its docstring lists them ("" = the package).
COMPLETION_LAYERS = ("report", "", "evaluator", "rollout", "episodes", "paper")


def _modules() -> dict[str, pathlib.Path]:
    mods = {}
    for folder, package in PACKAGES:
        for path in (REPO / folder).rglob("*.py"):
            parts = [package, *path.relative_to(REPO / folder).with_suffix("").parts]
            if parts[-1] == "__init__":
                parts.pop()
            mods[".".join(parts)] = path
    return mods


def _imports(name: str, path: pathlib.Path, mods) -> set[str]:
    """Every module ``name`` imports, at the top or inside a function (a lazy import is still
    an edge: it runs whenever that code does)."""
    def owner(dotted: str) -> str | None:
        while dotted and dotted not in mods:
            dotted = dotted.rpartition(".")[0]
        return dotted or None

    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                pkg = name if path.name == "__init__.py" else name.rpartition(".")[0]
                for _ in range(node.level - 1):
                    pkg = pkg.rpartition(".")[0]
                base = f"{pkg}.{base}" if base else pkg
            # ``from pkg import mod`` imports the module ``pkg.mod``; ``from mod import name``
            # imports ``mod``.
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base
                       for a in node.names]
        else:
            continue
        out |= {t for t in map(owner, targets) if t and t != name}
    return out


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    return {name: _imports(name, path, mods) for name, path in mods.items()}


def _circles(graph) -> list[set[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(comp)

    for v in graph:
        if v not in index:
            visit(v)
    return found


def test_the_graph_sees_lazy_and_relative_imports():
    graph = _graph()
    assert "rzjax.clip.pallas_attention" in graph["rzjax.clip.layers"]  # inside a function
    assert "rzjax.train_cli" in graph["rzjax.train.__main__"]
    assert "rzjax.atomic" in graph["rzjax.metrics_log"]  # ``from rzjax import atomic``


def test_the_env_table_imports_every_env_it_names():
    """One table (rzjax.tasks.registry) of imported classes: each env module is an edge."""
    graph = _graph()
    envs = {f"rzjax.tasks.{n}" for n in ("anymal_reach", "open_drawer", "peg_insertion",
                                         "point_mass", "push_cube", "stack_cube")}
    assert envs <= graph["rzjax.tasks.registry"]
    assert "rzjax.registry" not in graph and "rzjax.reward.toy" not in graph


def test_no_import_circle_but_the_known_ones():
    circles = _circles(_graph())
    new = [sorted(c) for c in circles if c not in KNOWN_CIRCLES]
    assert not new, f"import circles: {new}"
    # the ones cut by moving one name each
    for pair in (("rzjax.clip.io", "rzjax.clip.tokenizer"),
                 ("rzjax.clip.layers", "rzjax.clip.pallas_attention"),
                 ("rzjax.metrics_log", "rzjax.run_folder"), ("rzjax.policy", "rzjax.run_folder"),
                 ("rzjax.train", "rzjax.train_cli"), ("rzjax.evaluate", "rzjax.evaluate_cli"),
                 ("rzjax.tasks", "rzjax.tasks.registry")):
        assert not any(set(pair) <= c for c in circles), pair


def test_the_library_draws_in_no_command_line():
    graph = _graph()
    assert set(graph) >= CLI_MODULES, CLI_MODULES - set(graph)
    for name, deps in graph.items():
        if name not in CLI_MODULES:
            assert not deps & CLI_MODULES, (name, deps & CLI_MODULES)
    mods = _modules()
    parsers = {name for name, path in mods.items() if "import argparse" in path.read_text()}
    assert parsers <= CLI_MODULES | {"rzjax.cli"}, parsers - CLI_MODULES


def test_completion_modules_import_only_the_ones_below():
    graph = _graph()
    names = ["rzjax.completion" + (f".{m}" if m else "") for m in COMPLETION_LAYERS]
    assert {n for n in graph if n.startswith("rzjax.completion")} == set(names)
    for i, name in enumerate(names):
        inside = {d for d in graph[name] if d.startswith("rzjax.completion")}
        assert inside <= set(names[i + 1 :]), (name, sorted(inside - set(names[i + 1 :])))


@pytest.mark.parametrize("command", ["rzjax.train", "rzjax.evaluate", "rzjax.clip.convert"])
def test_each_command_still_runs_as_python_m(command, monkeypatch, capsys):
    """``python -m <command> --help``, in this process (runpy runs a package's __main__)."""
    monkeypatch.setattr(sys, "argv", [command, "--help"])
    with pytest.raises(SystemExit) as done:
        runpy.run_module(command, run_name="__main__", alter_sys=False)
    assert done.value.code == 0
    assert capsys.readouterr().out.startswith(f"usage: python -m {command} ")
