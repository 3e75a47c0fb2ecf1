"""The layout is a contract (DESIGN §1): imports point one way,
``components ← engine ← {systems, devices} ← scenes ← app ← benchmarks``, with systems and devices
independent siblings (neither imports the other); no import cycles between modules, nor between
sibling packages; no imports of our own modules inside functions (the usual way to hide a cycle),
and no ``importlib`` imports of them but the CLI's lazy load of its own command modules; no
private ``_name`` taken from another module; every package folder is installed under ``animesh.``.
The contract's messages name the modules and the import route that break it, and a violation
planted in a copy of the tree shows they do."""
from __future__ import annotations

import ast
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import grimp
import pytest

ROOT = Path(__file__).resolve().parents[2]
LAYERS = ["benchmarks", "app", "scenes", ("devices", "systems"), "engine", "components"]  # highest first; a tuple: independent siblings
PACKAGES = ["app", "scenes", "devices", "systems", "engine", "components", "benchmarks"]


def build_graph():
    return grimp.build_graph(*[f"animesh.{p}" for p in PACKAGES], cache_dir=None)


@pytest.fixture(scope="module")
def graph():
    return build_graph()


def _route_text(route) -> str:
    """One import route: ``a → b → c`` (grimp's Route fans in at its heads and out at its tails)."""
    heads, tails = sorted(route.heads), sorted(route.tails)
    head = heads[0] if len(heads) == 1 else "{" + ", ".join(heads) + "}"
    tail = tails[0] if len(tails) == 1 else "{" + ", ".join(tails) + "}"
    return " → ".join([head, *route.middle, tail])


def layer_violations(graph) -> list[str]:
    """One line per package that imports against LAYERS, with every route it takes."""
    layers = [grimp.Layer(*[f"animesh.{m}" for m in layer], independent=True) if isinstance(layer, tuple)
              else f"animesh.{layer}" for layer in LAYERS]
    illegal = graph.find_illegal_dependencies_for_layers(layers=layers)
    return sorted(f"{d.importer} imports {d.imported}: " + "; ".join(_route_text(r) for r in sorted(d.routes))
                  for d in illegal)


def _cycles(nodes, successors) -> list[list[str]]:
    """Strongly connected components of more than one node (Tarjan), each sorted."""
    index, low, stack, on, cycles, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in successors(v):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10000))
    for m in sorted(nodes):
        if m not in index:
            visit(m)
    return cycles


def _sources():
    for top in PACKAGES:
        for f in sorted((ROOT / top).rglob("*.py")):
            yield f, ast.parse(f.read_text(encoding="utf-8"))


def test_layers_import_one_way(graph):
    lines = layer_violations(graph)
    assert not lines, "\n".join(lines)


def test_a_planted_violation_is_named_with_its_route(tmp_path):
    """The contract can fail: in a copy of the tree, systems importing devices (siblings) and app
    importing benchmarks are reported by module and route."""
    copy = tmp_path / "animesh"  # a namespace package, as the installed animesh is
    copy.mkdir()
    for top in PACKAGES:
        shutil.copytree(ROOT / top, copy / top, ignore=shutil.ignore_patterns("__pycache__", "data", "firmware"))
    with open(copy / "systems" / "fk.py", "a") as f:
        f.write("\nfrom animesh.devices import source as _planted  # noqa\n")
    with open(copy / "app" / "cli.py", "a") as f:
        f.write("\nimport animesh.benchmarks.trees  # noqa\n")
    code = ("import sys; sys.path.insert(0, sys.argv[1]); import animesh.app, test_architecture as t; "
            "print(animesh.app.__file__); print('\\n'.join(t.layer_violations(t.build_graph())))")
    r = subprocess.run([sys.executable, "-c", code, str(Path(__file__).parent)], capture_output=True, text=True,
                       timeout=600, env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(tmp_path)})
    assert r.returncode == 0, r.stderr
    where, *lines = r.stdout.splitlines()
    assert Path(where) == copy / "app" / "__init__.py"  # the copy was checked, not the installed tree
    assert any(line.startswith("animesh.systems imports animesh.devices: ")
               and "animesh.systems.fk → animesh.devices.source" in line for line in lines), lines
    assert any(line.startswith("animesh.app imports animesh.benchmarks: ")
               and "animesh.app.cli → animesh.benchmarks.trees" in line for line in lines), lines
    assert len(lines) == 2, lines


def test_nothing_but_benchmarks_and_tests_import_the_benchmarks(graph):
    users = {m for m in graph.find_modules_that_directly_import("animesh.benchmarks", as_package=True)
             if not m.startswith("animesh.benchmarks")}
    assert users == set()


def test_components_import_only_numpy_and_the_standard_library():
    for f, tree in _sources():
        if f.relative_to(ROOT).parts[0] != "components":
            continue
        for node in ast.walk(tree):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) and node.level == 0 else [])
            for n in names:
                top = n.split(".")[0]
                assert top in sys.stdlib_module_names or top == "numpy" or n.startswith("animesh.components"), \
                    f"{f.relative_to(ROOT)} imports {n}"


def test_only_the_renderer_imports_pyglet_among_systems(graph):
    for f, tree in _sources():
        rel = f.relative_to(ROOT)
        if rel.parts[0] != "systems" or rel.parts[:2] == ("systems", "render"):
            continue
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                mods = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""]
                assert not any(m.startswith("pyglet") for m in mods), f"{rel} imports pyglet"


def test_no_import_cycles_between_modules(graph):
    assert _cycles(graph.modules, graph.find_modules_directly_imported_by) == []


def test_no_import_cycles_between_sibling_packages(graph):
    """systems.editing and systems.modeling, app.session and app.studio ...: a package imports a
    sibling only if that sibling never imports it back, directly or around a ring."""
    packages = sorted(m for m in graph.modules if graph.find_children(m))
    siblings: dict[str, list[str]] = {}
    for pkg in packages:
        siblings.setdefault(pkg.rsplit(".", 1)[0], []).append(pkg)
    found = []
    for group in siblings.values():
        found += _cycles(group, lambda a, group=group: [
            b for b in group if b != a and graph.direct_import_exists(importer=a, imported=b, as_packages=True)])
    assert found == []


def test_no_function_level_imports_of_our_modules():
    found = []
    for f, tree in _sources():
        for fn in ast.walk(tree):
            if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            for node in ast.walk(fn):
                if isinstance(node, ast.ImportFrom) and (node.level or (node.module or "").startswith("animesh")):
                    found.append(f"{f.relative_to(ROOT)}:{node.lineno}")
                elif isinstance(node, ast.Import) and any(a.name.startswith("animesh") for a in node.names):
                    found.append(f"{f.relative_to(ROOT)}:{node.lineno}")
    assert found == []


def test_no_importlib_imports_of_our_modules_but_the_cli_commands():
    """An import by name hides a dependency from the contract; the one kept is app/cli.py's lazy
    load of its own command modules (every one of them in app, checked below)."""
    found = []
    for f, tree in _sources():
        rel = f.relative_to(ROOT)
        for node in ast.walk(tree):
            called = node.func if isinstance(node, ast.Call) else None
            name = (called.attr if isinstance(called, ast.Attribute) else called.id if isinstance(called, ast.Name)
                    else None)
            if name in ("import_module", "__import__", "spec_from_file_location") and rel != Path("app/cli.py"):
                found.append(f"{rel}:{node.lineno}: {name}")
    assert found == []
    from animesh.app.cli import COMMANDS
    assert all(mod.startswith("animesh.app.") for mod, *_ in COMMANDS.values())


def test_no_private_names_imported_across_modules():
    found = []
    for f, tree in _sources():
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.level or (node.module or "").startswith("animesh")):
                found += [f"{f.relative_to(ROOT)}: {node.module}.{a.name}" for a in node.names if a.name.startswith("_")]
    assert found == []


def test_every_package_folder_is_installed_under_animesh():
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    want = {"animesh." + ".".join(p.parent.relative_to(ROOT).parts)
            for top in PACKAGES for p in (ROOT / top).rglob("__init__.py")}
    listed = set(cfg["packages"])
    assert want <= listed
    for pkg in want:
        assert cfg["package-dir"][pkg] == pkg[len("animesh."):].replace(".", "/")
    # The rest are folders of data files only, inside a package (listed so setuptools does not
    # warn about importable folders it was not told of).
    for data in listed - want:
        parent = max((p for p in want if data.startswith(p + ".")), key=len, default=None)
        assert parent is not None, data
        folder = ROOT / cfg["package-dir"][parent] / data[len(parent) + 1:].replace(".", "/")
        assert folder.is_dir() and not list(folder.rglob("*.py")), data


def test_our_code_never_imports_the_bare_folder_names():
    bare = set(PACKAGES)
    found = []
    for f, tree in _sources():
        for node in ast.walk(tree):
            mods = ([a.name for a in node.names] if isinstance(node, ast.Import)
                    else [node.module or ""] if isinstance(node, ast.ImportFrom) and node.level == 0 else [])
            found += [f"{f.relative_to(ROOT)}: {m}" for m in mods if m.split(".")[0] in bare]
    assert found == []


def test_every_command_module_imports_and_has_its_functions():
    import importlib

    from animesh.app.cli import COMMANDS, build_parser, plugin_commands
    for name, (mod, add, run, _) in COMMANDS.items():
        m = importlib.import_module(mod)
        assert callable(getattr(m, add)) and callable(getattr(m, run)), name
    # bench lives in benchmarks (above app), reached through its entry point in pyproject.toml
    plugins = plugin_commands()
    assert {n: ep.value for n, ep in plugins.items()} == {"bench": "animesh.benchmarks.command"}
    bench = plugins["bench"].load()
    assert callable(bench.add_arguments) and callable(bench.run) and bench.HELP
    parser = build_parser()  # every command's arguments, with nothing hidden
    args = parser.parse_args(["bench", "--only", "match", "--quick"])
    assert args._run is bench.run and args.only == "match"


def test_a_users_own_engine_and_devices_packages_do_not_collide_with_ours(tmp_path):
    for name in ("engine", "devices"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "__init__.py").write_text(f"MINE = {name!r}\n")
    code = ("import engine, devices, animesh.engine.world, animesh.devices.source;"
            "print(engine.MINE, devices.MINE, animesh.engine.world.World.__name__)")
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=60,
                       env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(tmp_path)})
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["engine", "devices", "World"]


# Where ``id()`` may appear: a set of the buffers one call has counted, dropped when it returns
# (the arrays are alive all the while, so no identity is reused).
ID_ALLOWED = {"systems/editing/log.py"}


def test_no_cache_is_keyed_by_object_identity():
    """A cache keyed by ``id(obj)`` hands a new object the entry of a dead one that had the same
    address; caches here hold what they were made for and compare it by identity, or key by
    value. The check reads every module's syntax tree for calls of the builtin ``id``."""
    found = []
    for p in PACKAGES:
        for path in sorted((ROOT / p).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            tree = ast.parse(path.read_text(encoding="utf-8"))
            for node in ast.walk(tree):
                if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "id"
                        and rel not in ID_ALLOWED):
                    found.append(f"{rel}:{node.lineno}")
    assert not found, "id() used (a cache keyed by identity?): " + ", ".join(found)
