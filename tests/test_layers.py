"""The layers, read from the source (every ``import``, at module level or inside a function):
data flows one way — ``simulator`` → ``scenes`` → ``features`` → the application
(``catadioptric``) — so no module imports one of a higher layer, and no two modules import
each other, directly or through others (a package's ``__init__`` re-exporting its modules
is not a cycle). The renderer factory is one: every command's renders come from
``catadioptric.pipeline.renderers.make_renderer``."""
import ast
import os

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: import name → folder in the repository (pyproject's package-dir mapping)
FOLDERS = {"catadioptric.simulator": "simulator", "catadioptric.scenes": "scenes",
           "catadioptric.features": "features", "catadioptric": "catadioptric"}
LAYER = {"catadioptric.simulator": 0, "catadioptric.scenes": 1, "catadioptric.features": 2,
         "catadioptric": 3}


def _modules() -> dict:
    """Module name → (path, is_package) for every module of the four packages."""
    out = {}
    for pkg, folder in FOLDERS.items():
        top = os.path.join(ROOT, folder)
        for d, dirs, files in os.walk(top):
            dirs[:] = [x for x in dirs if x != "__pycache__"]
            for f in files:
                if not f.endswith(".py"):
                    continue
                parts = os.path.relpath(os.path.join(d, f), top)[:-3].split(os.sep)
                is_pkg = parts[-1] == "__init__"
                name = ".".join([pkg] + (parts[:-1] if is_pkg else parts))
                out[name] = (os.path.join(d, f), is_pkg)
    return out


MODULES = _modules()


def _imports(name: str) -> set:
    path, is_pkg = MODULES[name]
    with open(path, encoding="utf-8") as f:
        tree = ast.parse(f.read(), path)
    here = name if is_pkg else name.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = here
            for _ in range(max(node.level - 1, 0)):
                base = base.rsplit(".", 1)[0]
            mod = (base + ("." + node.module if node.module else "")) if node.level \
                else node.module
            subs = {f"{mod}.{a.name}" for a in node.names}
            found.update(subs)
            if not subs <= set(MODULES):  # `from pkg import module` uses the module only
                found.add(mod)
    return {m for m in found if m in MODULES and m != name}


GRAPH = {m: _imports(m) for m in MODULES}


def _layer(name: str) -> int:
    """The layer of the longest package name that ``name`` is in."""
    pkg = max((k for k in LAYER if name == k or name.startswith(k + ".")), key=len)
    return LAYER[pkg]


def test_the_scan_sees_the_packages():
    """The oracle for the scan itself: modules known to import each other are found."""
    assert "catadioptric.pipeline.setup" in GRAPH["catadioptric.demo.study"]
    assert "catadioptric.simulator.rendering.render" in GRAPH["catadioptric.pipeline.renderers"]
    assert "catadioptric.simulator.optics.geometry" in GRAPH["catadioptric.simulator.optics.device"]
    assert "catadioptric.fit.score_cmd" in GRAPH["catadioptric.cli"]  # inside a function
    assert "catadioptric.sweep.engine" in GRAPH["catadioptric.sweep"]  # an __init__
    assert len(MODULES) > 60
    assert _layer("catadioptric.simulator.rendering.render") == 0 and _layer("catadioptric.cli") == 3


def test_no_module_imports_a_higher_layer():
    up = [(m, y) for m, ys in GRAPH.items() for y in ys if _layer(y) > _layer(m)]
    assert not up, up


def test_no_import_cycles():
    graph = GRAPH

    def reaches(a):
        seen, stack = set(), [a]
        while stack:
            for y in graph.get(stack.pop(), ()):
                if y not in seen:
                    seen.add(y)
                    stack.append(y)
        return seen
    cycles = sorted({tuple(sorted((m, y))) for m, ys in graph.items() for y in ys
                     if m in reaches(y)})
    assert not cycles, cycles


def test_one_renderer_factory():
    """In the application layer only the factory constructs renderers from settings; the
    one other module that builds them is ``device.checks``, the device checks (moved there
    from the simulator, where this test did not look): they render probe scenes that no
    scene file describes, each with the renderer and sample count its measurement needs."""
    makers = []
    for m, (path, _) in MODULES.items():
        if _layer(m) < 3:
            continue
        with open(path, encoding="utf-8") as f:
            tree = ast.parse(f.read(), path)
        for node in ast.walk(tree):
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                    and node.func.id in ("Renderer", "OnePassRenderer")):
                makers.append(m)
    assert set(makers) == {"catadioptric.pipeline.renderers", "catadioptric.device.checks"}, makers


def test_the_simulator_subpackages_show_its_layers():
    """Inside the simulator: ``optics`` (device, patterns, calibration), ``capture`` (camera
    and projector models) and ``files`` import no other subpackage; ``rendering`` (scenes,
    integrators, renderers) imports ``optics`` and nothing above it. The shared modules
    (errors, checks, runtime, _llvm) import none of the subpackages."""
    sim = "catadioptric.simulator."
    subs = ("optics", "rendering", "capture", "files")

    def sub(name):
        rest = name[len(sim):].split(".")[0] if name.startswith(sim) else None
        return rest if rest in subs else None
    allowed = {"optics": set(), "capture": set(), "files": set(), "rendering": {"optics"},
               None: set()}
    bad = [(m, y) for m, ys in GRAPH.items() if m.startswith(sim) for y in ys
           if sub(y) and sub(y) != sub(m) and sub(y) not in allowed[sub(m)]]
    assert not bad, bad
    assert {sub(m) for m in MODULES if m.startswith(sim)} == set(subs) | {None}


APP = "catadioptric."


def _app_package(name: str) -> str | None:
    """The application package a module is in (``pipeline``, ``output``, ``demo``, …; None
    for ``cli`` and the top ``__init__``)."""
    if _layer(name) < 3 or not name.startswith(APP):
        return None
    rest = name[len(APP):].split(".")
    return rest[0] if len(rest) > 1 or MODULES[name][1] else None


def _is_command(name: str) -> bool:
    with open(MODULES[name][0], encoding="utf-8") as f:
        tree = ast.parse(f.read())
    return any(isinstance(n, ast.FunctionDef) and n.name.startswith("cmd_") for n in tree.body)


COMMANDS = {m for m in MODULES if _layer(m) == 3 and _is_command(m)}


def test_the_application_is_packages_and_cli():
    """Every application module lives in a package, except the command line itself."""
    top = [m for m in MODULES if _layer(m) == 3 and _app_package(m) is None]
    assert sorted(top) == ["catadioptric", "catadioptric.cli"], top
    assert {"pipeline", "output", "render", "demo", "design", "fit", "device", "stability",
            "sweep"} == {_app_package(m) for m in MODULES if _app_package(m)}
    assert len(COMMANDS) >= 10, COMMANDS  # the oracle: the scan finds the commands


def test_output_and_pipeline_sit_under_the_commands_and_studies():
    allowed = {"output": {"output"}, "pipeline": {"output", "pipeline"}}
    bad = [(m, y) for m, ys in GRAPH.items() if _app_package(m) in allowed for y in ys
           if _layer(y) == 3 and _app_package(y) not in allowed[_app_package(m)]]
    assert not bad, bad


def test_no_command_imports_another_and_only_the_cli_dispatches():
    bad = [(m, y) for m, ys in GRAPH.items() for y in ys
           if y in COMMANDS and m != "catadioptric.cli"]
    assert not bad, bad
    assert COMMANDS <= GRAPH["catadioptric.cli"], COMMANDS - GRAPH["catadioptric.cli"]
