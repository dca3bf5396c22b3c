"""The wheel installs one top-level package: ``catadioptric`` (with ``catadioptric.simulator``,
``catadioptric.scenes``, ``catadioptric.features``), so it lives beside an unrelated
package named ``features`` or ``scenes`` in the same environment."""
import os
import shutil
import subprocess
import sys
import sysconfig

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def run(*args, **kw):
    r = subprocess.run(list(args), capture_output=True, text=True, timeout=600, **kw)
    assert r.returncode == 0, (args, r.stdout[-2000:], r.stderr[-2000:])
    return r


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    """The project's wheel, built offline (no build isolation: setuptools and wheel come from
    the test environment, ``pip install -e '.[test]'``) from a copy of the source tree:
    setuptools reuses a checkout's ``build/`` folder, and one left there by an older layout
    would put its modules into the wheel (a clean clone has none)."""
    out = tmp_path_factory.mktemp("wheel")
    src = tmp_path_factory.mktemp("src") / "catadioptric"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(
        ".git", ".venv", "build", "out", "*.egg-info", "__pycache__", ".pytest_cache"))
    run(sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation",
        "--wheel-dir", str(out), str(src), cwd=str(out))
    (whl,) = [p for p in out.iterdir() if p.suffix == ".whl"]
    return whl


def test_the_wheel_adds_one_top_level_package(wheel, tmp_path):
    """Installed into a fresh virtual environment that already holds an unrelated package
    named ``features``: both import, each its own (the project's dependencies come from the
    test environment's site-packages through a path file, which runs none of its .pth hooks,
    so the checkout's editable install cannot answer the imports)."""
    env = tmp_path / "venv"
    run(sys.executable, "-m", "venv", "--without-pip", str(env))
    py = str(env / "bin" / "python")
    site = run(py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"
               ).stdout.strip()
    (tmp_path / "other" / "features").mkdir(parents=True)
    (tmp_path / "other" / "features" / "__init__.py").write_text('WHAT = "unrelated"\n')
    # the unrelated package, installed as a plain folder of the new environment
    os.rename(tmp_path / "other" / "features", os.path.join(site, "features"))
    before = set(os.listdir(site))
    run(sys.executable, "-m", "pip", "--python", py, "install", "--quiet", "--no-deps",
        str(wheel), cwd=str(tmp_path))
    added = set(os.listdir(site)) - before
    assert {a for a in added if not a.endswith(".dist-info")} == {"catadioptric"}, added
    with open(os.path.join(site, "_deps.pth"), "w") as f:
        f.write(sysconfig.get_paths()["purelib"] + "\n")
    code = (
        "import features, catadioptric.features.linear as l, catadioptric.simulator.optics.geometry as g, "
        "catadioptric.scenes.pcb as p, importlib.util as u\n"
        "assert features.WHAT == 'unrelated', features.__file__\n"
        f"assert all(m.__file__.startswith({site!r}) for m in (l, g, p)), (l, g, p)\n"
        "assert u.find_spec('simulator') is None and u.find_spec('scenes') is None\n"
        "import catadioptric.scenes as s, os\n"
        "assert os.path.isfile(os.path.join(os.path.dirname(s.__file__), 'pcb.toml'))\n"
        "import catadioptric.demo as d, catadioptric.pipeline as q\n"
        "assert os.path.isfile(os.path.join(os.path.dirname(d.__file__), 'assets', 'relight.js'))\n"
        "assert os.path.isfile(os.path.join(os.path.dirname(q.__file__), 'data', "
        "'rung_errors.json'))\n"
        "print('ok')\n")
    r = run(py, "-c", code, cwd=str(tmp_path))
    assert r.stdout.strip() == "ok"
    # every package of the source tree is in the wheel (pyproject lists them by name)
    def packages(top):
        return {os.path.relpath(d, top) for d, _, fs in os.walk(top) if "__init__.py" in fs}
    source = packages(os.path.join(ROOT, "catadioptric"))
    assert source <= packages(os.path.join(site, "catadioptric")), source
