"""Design-space sweeps on a local Ray cluster (2 workers): the same values as a serial run,
resume after the driver is killed, failing points recorded, bad sweep files refused; and on
a real multi-node cluster (--address): a worker node lost mid-sweep, the driver killed and
rerun, nothing of the sweep left on the cluster."""
import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import pytest
from clirun import run_cli, run_subprocess

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SMOKE = os.path.join(ROOT, "benchmarks", "sweeps", "smoke.toml")


def cli(*args, **kw):
    return run_subprocess(*args, timeout=600, **kw)  # a fresh interpreter: these start Ray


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
    s = run_cli("sweep", "--config", SMOKE, "--out", tmp_path / "serial", "--serial",
                "--quiet")  # in this process: serial runs start no Ray
    assert s.returncode == 0, s.stderr
    a, b = _results(tmp_path / "ray"), _results(tmp_path / "serial")
    assert a.keys() == b.keys() and len(a) == 4
    for k in a:
        assert a[k]["status"] == b[k]["status"] == "ok"
        for o in ("parallax_deg", "field_homogeneity", "power_on_object"):
            # not ==: a Ray task runs Dr.Jit with its CPU share of threads, the serial run
            # with all cores, and Dr.Jit splits its reductions by the thread count
            assert a[k][o] == pytest.approx(b[k][o], rel=1e-6), (k, o)
    csv = (tmp_path / "ray" / "results.csv").read_text().splitlines()
    assert len(csv) == 5 and csv[0].startswith("optics.mirror_alpha,device.focal_length_mm")
    # every Monte Carlo objective has its SE column (the geometric parallax has none)
    head = csv[0].split(",")
    assert {"field_homogeneity_se", "power_on_object_se"} <= set(head)
    assert "parallax_deg_se" not in head
    for line in csv[1:]:
        row = dict(zip(head, line.split(",")))
        assert 0 < float(row["field_homogeneity_se"]) < 0.1, row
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
    """SIGKILL the driver of an embedded cluster once a point is cached: the finished points
    survive, no Ray process is left behind, and the rerun computes only the missing ones."""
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
    # the rerun in this process (--serial, no second cluster: what is cached is the same
    # for both engines, and the rerun on a cluster is test_cluster_driver_killed_and_rerun's)
    r = run_cli("sweep", "--config", f, "--out", out, "--serial")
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
    ('[sweep]\nobjectives = ["parallax_deg"]\n[grid]\n"optics.mirror_alpha" = [0.1]\n'
     '[objective_settings]\nseeds = 1\n', "seeds = 1"),
    ('[sweep]\nobjectives = ["parallax_deg"]\n[grid]\n"optics.mirror_alpha" = [0.1]\n'
     '[objective_settings]\nspp = "many"\n', "spp"),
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


# ---------------------------------------------------------------------------------------
# a real multi-node cluster (ray.cluster_utils.Cluster: a head and a worker node, each with
# its own raylet, on this machine), joined with --address
# ---------------------------------------------------------------------------------------
SIX = '"optics.mirror_alpha" = [0.1, 0.15, 0.2, 0.25, 0.3, 0.35]'
WAIT_S = 300  # bounds for what takes seconds on an idle machine (generous: a loaded one)
GONE_S = 30  # the bound for Ray to stop a finished or dead driver's workers


@contextlib.contextmanager
def _cluster_env(tag):
    """RAY_TMPDIR = ``tag`` (the nodes' sockets, logs and "current cluster" file, and a mark
    their processes inherit) and no token authentication (it would create ~/.ray's token),
    only around the calls that start or stop nodes, so that no other test's Ray sees them."""
    keep = {k: os.environ.get(k) for k in ("RAY_TMPDIR", "RAY_AUTH_MODE")}
    os.environ.update(RAY_TMPDIR=tag, RAY_AUTH_MODE="disabled")
    try:
        yield
    finally:
        for k, v in keep.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


class TwoNodes:
    """A head (1 CPU) and a worker node (1 CPU)."""

    def __init__(self, tag):
        from ray.cluster_utils import Cluster
        self.tag = tag
        with _cluster_env(tag):
            self.cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1},
                                   enable_token_auth=False)
        self.address = self.cluster.address
        self.env = {**os.environ, "RAY_TMPDIR": tag, "RAY_AUTH_MODE": "disabled"}

    def add_worker(self):
        with _cluster_env(self.tag):
            return self.cluster.add_node(num_cpus=1)

    def worker(self):
        """The worker node, added if there is none (a test before removed it)."""
        return next(iter(self.cluster.worker_nodes), None) or self.add_worker()

    def kill(self, node):
        """The node lost: SIGKILL to its raylet and the other processes it started."""
        with _cluster_env(self.tag):
            self.cluster.remove_node(node, allow_graceful=False)

    def shutdown(self):
        with _cluster_env(self.tag):
            self.cluster.shutdown()

    def head_alive(self):
        from catadioptric.sweep.engine import _gcs_answers, _split
        return (self.cluster.head_node is not None
                and self.cluster.head_node.remaining_processes_alive()
                and _gcs_answers(*_split(self.address)))


def _holding(tag):
    """Processes with a file open under ``tag`` (a Ray session's logs): Ray's processes of
    that temp folder, whatever their title has done to their command line or environment."""
    found = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        if int(pid) == os.getpid():
            continue
        try:
            fds = os.listdir(f"/proc/{pid}/fd")
        except OSError:
            continue
        for fd in fds:
            try:
                if os.readlink(f"/proc/{pid}/fd/{fd}").startswith(tag + "/"):
                    found.append(pid)
                    break
            except OSError:
                pass
    return found


@pytest.fixture(scope="module")
def two_nodes():
    """One cluster for this module's cluster tests (starting one takes seconds), in a temp
    folder of its own; shut down at the end, also when a test fails, and then none of its
    processes may be left."""
    tag = tempfile.mkdtemp(prefix="rc", dir="/tmp")  # short: socket paths < 108 characters
    nodes = None
    try:
        nodes = TwoNodes(tag)
        yield nodes
    finally:
        if nodes is not None:
            nodes.shutdown()
        def left():
            return sorted(set(_ray_processes(tag)) | set(_holding(tag)))
        deadline = time.time() + GONE_S
        while time.time() < deadline and left():
            time.sleep(0.5)
        remaining = left()
        shutil.rmtree(tag, ignore_errors=True)
        assert not remaining, _describe(remaining)


class SerialRun:
    """The six points of the cluster tests run one by one in one process (--serial), started
    at once (it runs while the cluster starts), its rows when asked for."""

    def __init__(self, d):
        self.out, self.rows_ = d / "out", None
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "catadioptric.cli", "sweep", "--config",
             str(_sweep_file(d, SIX)), "--out", str(self.out), "--serial", "--quiet"],
            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)

    def rows(self):
        if self.rows_ is None:
            err = self.proc.communicate(timeout=WAIT_S)[1]
            assert self.proc.returncode == 0, err
            self.rows_ = _results(self.out)
        return self.rows_

    def stop(self):
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.communicate()


@pytest.fixture(scope="module")
def serial_six(tmp_path_factory):
    run = SerialRun(tmp_path_factory.mktemp("serial"))
    yield run
    run.stop()


def _proc(pid):
    """(parent pid, state, title, environment) of a process, or None once it is gone."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            title = f.read()
        with open(f"/proc/{pid}/environ", "rb") as f:
            env = f.read().split(b"\0")
        return int(fields[1]), fields[0], title, env
    except (OSError, ValueError, IndexError):
        return None


def _marked(driver):
    """Processes whose environment carries the marker of the sweep driven by ``driver``."""
    mark = f"CATADIOPTRIC_SWEEP={driver}-".encode()
    return [pid for pid in filter(str.isdigit, os.listdir("/proc"))
            if (p := _proc(pid)) is not None and p[1] != "Z"
            and any(e.startswith(mark) for e in p[3])]


def _sweep_processes(driver, nodes):
    """Processes of the sweep whose driver had pid ``driver``: on a joined cluster its job's
    workers carry CATADIOPTRIC_SWEEP=<driver pid>-<ns> in their environment. Also, as the
    sweeps are this cluster's only jobs, any job worker of its raylets (titled ray::…; not
    the raylets' own agents), in case a worker's title had overwritten its environment."""
    raylets = {n.all_processes["raylet"][0].process.pid for n in nodes.cluster.list_all_nodes()}
    found = set(_marked(driver))
    for pid in filter(str.isdigit, os.listdir("/proc")):
        p = _proc(pid)
        if p is not None and p[1] != "Z" and p[0] in raylets and p[2].startswith(b"ray::") \
                and not p[2].startswith((b"ray::DashboardAgent", b"ray::RuntimeEnvAgent")):
            found.add(pid)
    return sorted(found)


def _assert_none_left(driver, nodes):
    deadline = time.time() + GONE_S
    while time.time() < deadline and _sweep_processes(driver, nodes):
        time.sleep(0.5)
    left = _sweep_processes(driver, nodes)
    assert not left, _describe(left)


def _cached(out):
    d = out / "points"
    return sorted(p.name for p in d.iterdir() if p.suffix == ".json") if d.is_dir() else []


def _start(f, out, nodes, log):
    return subprocess.Popen([sys.executable, "-m", "catadioptric.cli", "sweep", "--config",
                             str(f), "--out", str(out), "--address", nodes.address], cwd=ROOT,
                            env=nodes.env, stdout=subprocess.DEVNULL, stderr=log)


def _wait_until(cond, proc, what):
    deadline = time.time() + WAIT_S
    while not cond():
        assert proc.poll() is None, f"the sweep ended (code {proc.returncode}) before {what}"
        assert time.time() < deadline, f"no {what} within {WAIT_S} s"
        time.sleep(0.1)


def _running_on(node):
    """Sweep tasks running now on ``node`` (workers whose parent is its raylet and whose
    title names the task)."""
    raylet = node.all_processes["raylet"][0].process.pid
    found = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        p = _proc(pid)
        if p is not None and p[0] == raylet and p[2].startswith(b"ray::_task"):
            found.append(pid)
    return found


def _assert_equal_to_serial(rows, serial):
    assert rows.keys() == serial.keys() and len(rows) == 6
    for k, r in rows.items():
        assert r["status"] == serial[k]["status"] == "ok", r
        for o in ("parallax_deg", "field_homogeneity"):
            # not ==: the tasks run Dr.Jit with 1 thread, the serial run with all cores
            assert r[o] == pytest.approx(serial[k][o], rel=1e-6), (k, o)


def test_cluster_a_worker_node_lost_mid_sweep(tmp_path, serial_six, two_nodes):
    """--address: the worker node is removed while it computes a point; Ray retries that
    point on the head, every point finishes with the serial run's objectives, the cluster
    (its head) keeps running, and nothing of the sweep is left on it."""
    worker = two_nodes.worker()
    f = _sweep_file(tmp_path, SIX)
    out = tmp_path / "out"
    with open(tmp_path / "stderr", "w") as log:
        proc = _start(f, out, two_nodes, log)
        try:
            _wait_until(lambda: _cached(out), proc, "cached point")
            _wait_until(lambda: _running_on(worker), proc, "point on the worker node")
            two_nodes.kill(worker)  # its raylet, and the point it computes
            proc.wait(timeout=WAIT_S)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    err = (tmp_path / "stderr").read_text()
    assert proc.returncode == 0, err
    assert "6 points, 0 cached, 6 to compute" in err
    _assert_equal_to_serial(_results(out), serial_six.rows())
    _assert_none_left(proc.pid, two_nodes)
    assert two_nodes.head_alive()


def test_cluster_driver_killed_and_rerun(tmp_path, serial_six, two_nodes):
    """--address: SIGKILL the driver once a point is cached: Ray stops its tasks' workers
    (nothing of the sweep is left), the cluster keeps running, and a rerun against it
    computes only the missing points, with the serial run's objectives."""
    two_nodes.worker()  # the first test removed it
    f = _sweep_file(tmp_path, SIX)
    out = tmp_path / "out"
    with open(tmp_path / "stderr", "w") as log:
        proc = _start(f, out, two_nodes, log)
        try:
            _wait_until(lambda: _cached(out) and _marked(proc.pid), proc,
                        "cached point while tasks run")
            running = _marked(proc.pid)  # its job's workers, by the marker
        finally:
            proc.send_signal(signal.SIGKILL)
            proc.wait()
    assert running  # which Ray must now stop, as it stops a dead driver's workers
    _assert_none_left(proc.pid, two_nodes)
    cached = len(_cached(out))  # nothing of the sweep is left, so this no longer changes
    assert 1 <= cached and not (out / "results.csv").exists()
    assert two_nodes.head_alive()
    with open(tmp_path / "stderr", "w") as log:
        rerun = _start(f, out, two_nodes, log)
        try:
            rerun.wait(timeout=WAIT_S)
        finally:
            if rerun.poll() is None:
                rerun.kill()
                rerun.wait()
    err = (tmp_path / "stderr").read_text()
    assert rerun.returncode == 0, err
    assert f"6 points, {cached} cached, {6 - cached} to compute" in err
    _assert_equal_to_serial(_results(out), serial_six.rows())
    _assert_none_left(rerun.pid, two_nodes)
    assert two_nodes.head_alive()


def test_no_cluster_at_the_address_is_a_one_line_error():
    """Joining a cluster whose head is gone (e.g. rerunning before restarting it): Ray's
    connect would wait forever; the sweep says so in one line (exit code 2) instead."""
    import socket

    from catadioptric.sweep.engine import ClusterLost, _check_head
    from catadioptric.simulator.errors import InputError
    with socket.socket() as s:  # a port where nothing listens
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(ClusterLost, match="no Ray cluster answers at .*:%d" % port) as e:
        _check_head(f"127.0.0.1:{port}", wait_s=0.5)
    assert isinstance(e.value, InputError) and "\n" not in str(e.value)
