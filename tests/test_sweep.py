"""Design-space sweeps on a local Ray cluster (2 workers): the same values as a serial run,
resume after the driver is killed, failing points recorded, bad sweep files refused."""
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SMOKE = os.path.join(ROOT, "benchmarks", "sweeps", "smoke.toml")


def cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "catadioptric.cli", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=600, **kw)


@pytest.fixture
def ray_tmp(monkeypatch):
    """A Ray temp folder of this test's own (short: Ray's socket paths must stay under 108
    characters). The sweeps started here inherit it through RAY_TMPDIR, so their cluster's
    processes carry it on their command lines and can be told from those of any other Ray
    on the machine (e.g. a second test suite running at the same time)."""
    d = tempfile.mkdtemp(prefix="rt", dir="/tmp")
    monkeypatch.setenv("RAY_TMPDIR", d)
    yield d
    shutil.rmtree(d, ignore_errors=True)


def _ray_processes(tag):
    """Processes of the Ray cluster whose temp folder is ``tag``: those that inherited
    RAY_TMPDIR = tag (the driver's children: GCS, raylet, workers) or name it on their
    command line. Not this test process."""
    found = []
    for pid in os.listdir("/proc"):
        if not pid.isdigit() or int(pid) == os.getpid():
            continue
        try:
            with open(f"/proc/{pid}/environ", "rb") as f:
                env = f.read().split(b"\0")
            with open(f"/proc/{pid}/cmdline", "rb") as f:
                cmd = f.read()
        except OSError:  # gone meanwhile, or not ours to read
            continue
        if f"RAY_TMPDIR={tag}".encode() in env or tag.encode() in cmd:
            found.append(pid)
    return found


def _describe(pids):
    out = []
    for p in pids:
        try:
            stat = open(f"/proc/{p}/stat").read().split(")")[1].split()
            cmd = open(f"/proc/{p}/cmdline", "rb").read()[:70].replace(b"\0", b" ").decode()
            out.append(f"{p} {cmd!r} state {stat[0]} ppid {stat[1]}")
        except OSError:
            pass
    return out


def _results(folder):
    rows = json.loads((folder / "results.json").read_text())["rows"]
    return {json.dumps(r["point"], sort_keys=True): r for r in rows}


def test_ray_equals_serial_and_leaves_nothing_running(tmp_path, ray_tmp):
    """The shipped smoke sweep on Ray with 2 workers gives exactly the objectives of the same
    points run one by one in this process (every point is a pure function of its config),
    writes results.csv, and stops its embedded cluster."""
    r = cli("sweep", "--config", SMOKE, "--out", str(tmp_path / "ray"), "--workers", "2",
            "--quiet")
    assert r.returncode == 0, r.stderr
    s = cli("sweep", "--config", SMOKE, "--out", str(tmp_path / "serial"), "--serial",
            "--quiet")
    assert s.returncode == 0, s.stderr
    a, b = _results(tmp_path / "ray"), _results(tmp_path / "serial")
    assert a.keys() == b.keys() and len(a) == 4
    for k in a:
        assert a[k]["status"] == b[k]["status"] == "ok"
        for o in ("parallax_deg", "field_homogeneity", "power_on_object"):
            assert a[k][o] == b[k][o], (k, o)
    csv = (tmp_path / "ray" / "results.csv").read_text().splitlines()
    assert len(csv) == 5 and csv[0].startswith("optics.mirror_alpha,device.focal_length_mm")
    assert (tmp_path / "ray" / "pareto.png").stat().st_size > 1000
    deadline = time.time() + 30
    while time.time() < deadline and _ray_processes(ray_tmp):
        time.sleep(0.5)
    assert not _ray_processes(ray_tmp), _describe(_ray_processes(ray_tmp))


def _sweep_file(tmp_path, grid, objectives='["parallax_deg", "field_homogeneity"]'):
    f = tmp_path / "s.toml"
    f.write_text(f"""[sweep]
name = "tiny"
objectives = {objectives}
[grid]
{grid}
[objective_settings]
spp = 2
field_resolution = 8
""")
    return f


def test_resume_after_killing_the_driver(tmp_path, ray_tmp):
    """SIGKILL the driver once a point is cached: the finished points survive, no Ray
    process is left behind, and the rerun computes only the missing ones."""
    f = _sweep_file(tmp_path, '"optics.mirror_alpha" = [0.1, 0.15, 0.2, 0.25, 0.3, 0.35]')
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "catadioptric.cli", "sweep", "--config",
                             str(f), "--out", str(out), "--workers", "2", "--quiet"], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    points = out / "points"
    deadline = time.time() + 300
    while time.time() < deadline and proc.poll() is None:
        if points.is_dir() and any(p.suffix == ".json" for p in points.iterdir()):
            break
        time.sleep(0.1)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = len([p for p in points.iterdir() if p.suffix == ".json"])
    assert 1 <= done and not (out / "results.csv").exists()
    deadline = time.time() + 30
    while time.time() < deadline and _ray_processes(ray_tmp):
        time.sleep(0.5)
    assert not _ray_processes(ray_tmp), _describe(_ray_processes(ray_tmp))
    # every process of the killed sweep is gone, so the cache no longer changes
    cached = len([p for p in points.iterdir() if p.suffix == ".json"])
    assert cached >= done  # the points running at the kill may still have been written
    r = cli("sweep", "--config", str(f), "--out", str(out), "--workers", "2")
    assert r.returncode == 0, r.stderr
    assert f"6 points, {cached} cached, {6 - cached} to compute" in r.stderr
    assert len(_results(out)) == 6


def test_a_failing_point_is_recorded_and_the_sweep_goes_on(tmp_path):
    f = _sweep_file(tmp_path, '"device.hole_radius_mm" = [13.0, 500.0]',
                    objectives='["parallax_deg"]')
    r = cli("sweep", "--config", str(f), "--out", str(tmp_path / "o"), "--workers", "2")
    assert r.returncode == 0, r.stderr
    rows = _results(tmp_path / "o")
    ok = [x for x in rows.values() if x["status"] == "ok"]
    bad = [x for x in rows.values() if x["status"] == "failed"]
    assert len(ok) == 1 and len(bad) == 1 and "hole_radius_mm" in bad[0]["error"]


@pytest.mark.parametrize("body, word", [
    ('[sweep]\nobjectives = ["parallax_deg"]\n[grid]\n"optics.mirror_colour" = [1]\n',
     "mirror_colour"),
    ('[sweep]\nobjectives = ["parallax_deg"]\n[grid]\n', "empty"),
    ('[sweep]\nobjectives = ["parallax_deg"]\n[grid]\n"optics.mirror_alpha" = []\n',
     "non-empty"),
    ('[sweep]\nobjectives = ["happiness"]\n[grid]\n"optics.mirror_alpha" = [0.1]\n',
     "happiness"),
    ('[sweep]\nsearch = "genetic"\nobjectives = ["parallax_deg"]\n', "search"),
    ('[sweep\n', "TOML"),
    ('[sweep]\nobjectives = ["parallax_deg"]\n[grid]\n"camera.resolutoin" = [8]\n',
     "resolutoin"),
])
def test_bad_sweep_files(tmp_path, body, word):
    f = tmp_path / "bad.toml"
    f.write_text(body)
    out = tmp_path / "o"
    r = cli("sweep", "--config", str(f), "--out", str(out))
    assert r.returncode == 2 and word in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not out.exists()


@pytest.mark.parametrize("search", ["random", "bayes"])
def test_random_and_bayesian_search(tmp_path, search):
    """Random search and Optuna's TPE over a range: the requested number of points, each
    inside its range, the same points for the same seed; bayes minimises parallax by
    default (its direction), so its best point has the longest focal length tried. The
    objective is geometric (no Monte Carlo), so the comparison is exact."""
    from catadioptric.sweep import load_sweep, run_sweep
    f = tmp_path / "s.toml"
    f.write_text(f"""[sweep]
search = "{search}"
samples = 5
seed = 3
objectives = ["parallax_deg"]
[space]
"device.focal_length_mm" = {{ low = 30.0, high = 90.0 }}
""")
    spec = load_sweep(str(f))
    assert spec["direction"] == "minimize"
    runs = [run_sweep(spec, str(tmp_path / f"o{k}"), serial=True, progress=False)["rows"]
            for k in range(2)]
    fs = [[r["point"]["device.focal_length_mm"] for r in rows] for rows in runs]
    assert len(fs[0]) == 5 and fs[0] == fs[1]
    assert all(30.0 <= x <= 90.0 for x in fs[0])
    rows = runs[0]
    best = min(rows, key=lambda r: r["parallax_deg"])
    assert best["point"]["device.focal_length_mm"] == max(fs[0])
