"""The layout: a bpy-free core, relative imports inside the add-on, the files the README and CI
name, and the test-suite rules (tests import no tests, no ``sys.path`` edits, no absolute paths).
Static checks and subprocesses only: nothing here imports bpy."""
from __future__ import annotations

import ast
import os
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

from devtools.paths import ROOT

CORE = ROOT / "voice_anim"
BLENDER_PACKAGES = ("operators", "panels")


def _core_modules() -> list[str]:
    return sorted(m.name for m in pkgutil.walk_packages([str(CORE)], "voice_anim.")
                  if not m.name.endswith("__main__"))


def test_core_imports_without_bpy():
    """Every module of voice_anim/ imports with bpy (and mathutils) made unimportable."""
    modules = _core_modules()
    assert "voice_anim.motion.rig" in modules
    code = (
        "import sys, importlib\n"
        "sys.modules['bpy'] = None\nsys.modules['mathutils'] = None\nsys.modules['bmesh'] = None\n"
        f"for name in {modules!r}:\n"
        "    importlib.import_module(name)\n"
        "assert sys.modules['bpy'] is None\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().endswith("ok")


def _python_files(*folders: str) -> list[Path]:
    files = []
    for folder in folders:
        files += sorted((ROOT / folder).rglob("*.py"))
    return files


@pytest.mark.parametrize("path", _python_files("voice_anim", "operators", "panels") + [ROOT / "__init__.py"],
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_only_relative_imports_inside_the_package(path):
    """Extensions load as bl_ext.<repo>.voice_anim, so absolute imports of our own packages break."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    ours = {"voice_anim", "operators", "panels"}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                assert alias.name.split(".")[0] not in ours, f"{path}:{node.lineno}: absolute import {alias.name}"
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            assert (node.module or "").split(".")[0] not in ours, f"{path}:{node.lineno}: absolute import {node.module}"


def test_core_never_imports_bpy():
    """voice_anim/ never imports Blender modules. The one exception: a ``cli`` verb that
    drives bpy (``bake``, ``retarget --format blend``) may import it inside a function, so that
    importing the module itself stays bpy-free."""
    blender_modules = {"bpy", "mathutils", "bmesh", "bpy_extras", "gpu", "addon_utils"}

    def names_of(node):
        if isinstance(node, ast.Import):
            return [a.name for a in node.names]
        if isinstance(node, ast.ImportFrom) and node.level == 0:
            return [node.module or ""]
        return []

    for path in _python_files("voice_anim"):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        is_cli = path.parent.name == "cli"
        module_level = {id(n) for n in tree.body}
        for node in ast.walk(tree):
            for name in names_of(node):
                if name.split(".")[0] not in blender_modules:
                    continue
                assert is_cli and id(node) not in module_level, \
                    f"{path}:{node.lineno} imports {name}; the core must stay bpy-free"


def test_root_init_only_registers():
    tree = ast.parse((ROOT / "__init__.py").read_text(encoding="utf-8"))
    functions = [n.name for n in tree.body if isinstance(n, ast.FunctionDef)]
    assert functions == ["register", "unregister"]
    others = [n for n in tree.body if not isinstance(n, (ast.FunctionDef, ast.Import, ast.ImportFrom, ast.Expr))]
    assert not others, "the root __init__.py only imports, registers and unregisters"


def test_layout_exists():
    for rel in ("blender_manifest.toml", "__init__.py", "voice_anim", "operators", "panels", "grammars",
                "tests/core", "tests/blender", "tests/support", "tests/conftest.py", "devtools", "bench",
                "README.md", "run", ".ci/run"):
        assert (ROOT / rel).exists(), rel
    assert os.access(ROOT / "run", os.X_OK)
    ci = (ROOT / ".ci" / "run").read_text()
    assert "./run test" in ci
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert "./run demo" in readme and "./run test" in readme


# --- the house rules: sizes and import cycles --------------------------------------------------

ADDON_FILES = _python_files("voice_anim", "operators", "panels")
MAX_FUNCTION_LINES = 100
MAX_MODULE_LINES = 800


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _own_imports(path: Path, known: set[str]) -> set[str]:
    """The add-on modules ``path`` imports (relative imports resolved; a name imported from a
    package counts as its submodule when it is one), at module level or inside functions."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if not (isinstance(node, ast.ImportFrom) and node.level):
            continue
        base = package.split(".")[:len(package.split(".")) - node.level + 1]
        module = ".".join(base + ([node.module] if node.module else []))
        for alias in node.names:
            sub = f"{module}.{alias.name}" if module else alias.name
            found.add(sub if sub in known else module)
    return found & known


def test_no_function_or_module_is_too_big_to_read():
    """No function over 100 lines and no module over 800 in the add-on: split it by role."""
    big = []
    for path in ADDON_FILES:
        source = path.read_text(encoding="utf-8")
        rel = path.relative_to(ROOT)
        if source.count("\n") > MAX_MODULE_LINES:
            big.append(f"{rel}: {source.count(chr(10))} lines")
        for node in ast.walk(ast.parse(source)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                length = node.end_lineno - node.lineno + 1
                if length > MAX_FUNCTION_LINES:
                    big.append(f"{rel}:{node.lineno} {node.name}: {length} lines")
    assert not big, big


def test_no_import_cycles():
    """The add-on's modules import each other without a cycle, counting imports inside
    functions too (a cycle there is still a cycle, only hidden)."""
    known = {_module_name(p) for p in ADDON_FILES}
    graph = {_module_name(p): _own_imports(p, known) for p in ADDON_FILES}
    done: set[str] = set()

    def visit(module: str, trail: list[str]) -> None:
        if module in trail:
            cycle = trail[trail.index(module):] + [module]
            pytest.fail("import cycle: " + " -> ".join(cycle))
        if module in done:
            return
        for target in sorted(graph.get(module, ())):
            visit(target, trail + [module])
        done.add(module)

    for module in sorted(graph):
        visit(module, [])


# --- the test suite and the benchmarks ---------------------------------------------------------

def _imported_modules(tree: ast.AST) -> list[tuple[int, str]]:
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            found += [(node.lineno, node.module or "")]
            found += [(node.lineno, f"{node.module}.{a.name}") for a in node.names]
    return found


def _edits_sys_path(tree: ast.AST) -> list[int]:
    """Lines that change ``sys.path`` (a call on it, an assignment to it or to a slice of it)."""
    def is_sys_path(node):
        return (isinstance(node, ast.Attribute) and node.attr == "path"
                and isinstance(node.value, ast.Name) and node.value.id == "sys")

    lines = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and is_sys_path(node.func.value):
            lines.append(node.lineno)
        elif isinstance(node, (ast.Assign, ast.AugAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for target in targets:
                if is_sys_path(target) or (isinstance(target, ast.Subscript) and is_sys_path(target.value)):
                    lines.append(node.lineno)
    return lines


SUITE_FILES = _python_files("tests", "bench", "devtools")


@pytest.mark.parametrize("path", SUITE_FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_suite_files_follow_the_layout_rules(path):
    """No test imports a test (shared code is in tests/support or devtools), no benchmark or
    devtools module imports the tests, only tests/conftest.py edits sys.path, and no path of
    this checkout is written into a file (everything is relative to the project root)."""
    rel = path.relative_to(ROOT)
    source = path.read_text(encoding="utf-8")
    tree = ast.parse(source, filename=str(path))
    for lineno, name in _imported_modules(tree):
        parts = name.split(".")
        assert not any(part.startswith("test_") or part == "conftest" for part in parts), \
            f"{rel}:{lineno} imports {name}: move what it shares to tests/support/"
        if rel.parts[0] != "tests":
            assert parts[0] != "tests", f"{rel}:{lineno} imports {name}: shared helpers go to devtools/"
    if rel != Path("tests", "conftest.py"):
        assert not _edits_sys_path(tree), f"{rel}:{_edits_sys_path(tree)} edits sys.path"
    for absolute in {str(ROOT), str(ROOT.parent / "shared")}:
        assert absolute not in source, f"{rel} names {absolute}: use devtools.paths"


def test_test_modules_are_unique_top_level_names():
    """pytest's default (prepend) import mode imports each test file by its bare name, so names
    must be unique across tests/core and tests/blender. The test folders have no __init__.py on
    purpose: the project root has one (the add-on's), and a package chain up to it would make
    pytest import the whole add-on, and bpy with it, before conftest.py picks the test profile.
    Only tests/support/ is a package (``tests.support``)."""
    tests = ROOT / "tests"
    for folder in (tests, tests / "core", tests / "blender"):
        assert not (folder / "__init__.py").exists(), folder
    assert (tests / "support" / "__init__.py").exists()
    names = [p.name for p in tests.rglob("test_*.py")]
    assert len(names) == len(set(names)), sorted(n for n in names if names.count(n) > 1)
    assert all(p.parent.name in ("core", "blender") for p in tests.rglob("test_*.py"))
