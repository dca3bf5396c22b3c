"""Computing the points: one point (cached under its content hash), and the sweep on Ray
(an embedded cluster, or one at ``--address``) or serially, with the head watched and a
reaper for the embedded cluster's processes (:mod:`.reaper`)."""
from __future__ import annotations

import contextlib
import hashlib
import json
import os
import subprocess
import sys
import time

from catadioptric.simulator.errors import InputError

from .objectives import OBJECTIVES
from .spec import grid_points, point_config, point_key, random_points


def evaluate_point(spec, values, cache_dir: str | None = None) -> dict:
    """Compute one point's objectives (a pure function of its configuration); with
    ``cache_dir``, the result is written there atomically under its key."""
    from catadioptric.simulator.files.io import write_json
    t0 = time.perf_counter()
    row = {"point": values, "status": "ok"}
    try:
        key = point_key(spec, values)
        row["key"] = key
        cfg = point_config(spec, values)
        done = {}
        for name in spec["objectives"]:
            fn = OBJECTIVES[name]
            if fn not in done:
                done[fn] = fn(cfg, spec["settings"])
            row[name] = float(done[fn][name])
            if name + "_se" in done[fn]:
                row[name + "_se"] = float(done[fn][name + "_se"])
    except InputError as e:  # an invalid point: recorded, the sweep goes on
        row = {"point": values, "status": "failed", "error": str(e),
               "key": row.get("key") or hashlib.sha256(
                   json.dumps(values, sort_keys=True, default=str).encode()).hexdigest()[:20]}
    row["seconds"] = round(time.perf_counter() - t0, 3)
    if cache_dir is not None:
        write_json(os.path.join(cache_dir, f"{row['key']}.json"), row)
    return row


_SLOT_LOCK = None


def _worker_slot(root: str) -> str:
    """A kernel-cache directory of this worker's own: the first free ``slot-<k>`` under
    ``root`` (held by an advisory lock for the worker's life), so a rerun's workers find
    the kernels their predecessors compiled."""
    import fcntl
    global _SLOT_LOCK
    for k in range(1024):
        d = os.path.join(root, f"slot-{k}")
        os.makedirs(d, exist_ok=True)
        fd = os.open(os.path.join(d, ".lock"), os.O_CREAT | os.O_RDWR, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        _SLOT_LOCK = fd
        return d
    raise RuntimeError("no free kernel-cache slot")


def _task(spec, values, cache_dir, cpus, kernel_cache_root):
    """A Ray task: Dr.Jit's thread count and the cross-validations' processes (joblib's
    ``LOKY_MAX_CPU_COUNT``) = the task's CPU share, its own kernel cache."""
    if "drjit" not in sys.modules:
        os.environ["DRJIT_CACHE_DIR"] = _worker_slot(kernel_cache_root)
    os.environ["LOKY_MAX_CPU_COUNT"] = str(max(1, int(round(cpus))))
    from catadioptric.simulator.runtime import dr
    dr.set_thread_count(max(1, int(round(cpus))))
    return evaluate_point(spec, values, cache_dir)


#: The reaper script (:mod:`.reaper`), run by path with ``-I``: it imports nothing of the
#: project and starts before Ray does.
REAPER = os.path.join(os.path.dirname(os.path.abspath(__file__)), "reaper.py")


@contextlib.contextmanager
def ray_cluster(address: str | None, workers: int | None):
    """Ray for a sweep, yielding the engine's facts. With ``address``: join that cluster
    (and leave it running); the sweep's job carries the marker ``CATADIOPTRIC_SWEEP=<driver
    pid>-<ns>`` in its workers' environment (a runtime env), so its processes can be told
    from the cluster's own — Ray stops them once the driver exits or dies, also by SIGKILL.
    Without: start an embedded one sized to the cores and stop it afterwards — also when
    this driver is killed with SIGKILL: every process of the embedded cluster inherits a
    marker in its environment, and a small reaper process, started first, kills whatever
    carries it once the driver is gone (Linux /proc)."""
    import ray
    if ray.is_initialized():
        yield {}
        return
    started = time.perf_counter()
    reaper = None
    if address is None:
        marker = f"CATADIOPTRIC_SWEEP={os.getpid()}-{time.time_ns()}"
        os.environ["CATADIOPTRIC_SWEEP"] = marker.split("=", 1)[1]
        if os.path.isdir("/proc"):
            reaper = subprocess.Popen([sys.executable, "-I", REAPER, str(os.getpid()), marker],
                                      stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL, start_new_session=True)
    if address:
        _check_head(address)  # ray.init would wait for a dead head forever
        marker = f"{os.getpid()}-{time.time_ns()}"
        kw = dict(address=address, runtime_env={"env_vars": {"CATADIOPTRIC_SWEEP": marker}})
    else:
        kw = dict(num_cpus=workers or os.cpu_count())
    try:
        ray.init(include_dashboard=False, log_to_driver=False, configure_logging=False,
                 logging_level="ERROR", **kw)
        yield {"ray_start_seconds": round(time.perf_counter() - started, 2),
               "cluster_cpus": ray.cluster_resources().get("CPU"),
               "address": address or "embedded"}
    finally:
        if ray.is_initialized():
            ray.shutdown()
        if reaper is not None:
            reaper.kill()
            reaper.wait()
            os.environ.pop("CATADIOPTRIC_SWEEP", None)


HEAD_GRACE_S = 30.0  # the head (GCS) unreachable this long: the cluster is lost


def _gcs_answers(host: str, port: int, timeout: float = 2.0) -> bool:
    """Whether something accepts a TCP connection on the head's GCS port."""
    import socket
    try:
        socket.create_connection((host, port), timeout=timeout).close()
        return True
    except OSError:
        return False


def _split(hostport: str) -> tuple[str, int]:
    host, _, port = hostport.rpartition(":")
    return host.strip("[]"), int(port)


def _check_head(address: str, wait_s: float = 10.0) -> None:
    """Before joining: the head at ``address`` answers within ``wait_s`` — else a one-line
    error (Ray's own connect retries a dead head's address forever, also for ``auto``
    when Ray's record of the last cluster names a head that is gone)."""
    if "://" in address:  # Ray Client (ray://): Ray checks it
        return
    from ray._private import services
    try:
        resolved = services.canonicalize_bootstrap_address(address)
    except ConnectionError as e:  # auto: no cluster found on this machine
        raise ClusterLost(f"--address {address}: {e}") from None
    except Exception:  # Ray's internals moved (or an odd address): leave it to ray.init
        return
    try:
        host, port = _split(resolved)
    except (TypeError, ValueError):
        return
    deadline = time.monotonic() + wait_s
    while not _gcs_answers(host, port):
        if time.monotonic() > deadline:
            raise ClusterLost(f"--address {address}: no Ray cluster answers at {host}:{port} "
                              "(is its head running? start it with 'ray start --head')")
        time.sleep(1.0)


class _HeadWatch:
    """Whether the cluster's head still answers (a TCP connect to its GCS port, every 2 s
    at most): lost once it has not for ``HEAD_GRACE_S``. Without it, Ray ends the driver
    60 s after the head's GCS went away, with a C++ log line and exit code 1 (a raylet
    stopped gracefully with the head fails its tasks at once: LocalRayletDiedError)."""

    def __init__(self):
        import ray
        try:
            self.addr = _split(ray.get_runtime_context().gcs_address)
        except Exception:
            self.addr = None
        self.last_ok = self.last_try = time.monotonic()

    def lost(self) -> bool:
        now = time.monotonic()
        if self.addr is None or now - self.last_try < 2.0:
            return False
        self.last_try = now
        if _gcs_answers(*self.addr):
            self.last_ok = time.monotonic()
        return time.monotonic() - self.last_ok > HEAD_GRACE_S


class ClusterLost(InputError):
    """The sweep lost its Ray cluster (its head, or the raylet of the node this driver runs
    on): a one-line error (exit code 2), the finished points kept in the cache."""


def _lost(e: BaseException) -> bool:
    """Whether a task's error means this driver has lost the cluster, not only that the
    task's worker or node died (those are retried, then recorded as a failed point)."""
    import ray.exceptions as rx
    return isinstance(e, rx.LocalRayletDiedError)


def run_sweep(spec, out: str, *, address: str | None = None, workers: int | None = None,
              serial: bool = False, log=lambda *a: None, progress=True) -> dict:
    """All points of the sweep: cached ones loaded, the others computed on Ray (or in this
    process with ``serial``); returns the table (list of rows) and the run's facts."""
    from catadioptric.output.progress import Progress
    cache = os.path.join(out, "points")
    os.makedirs(cache, exist_ok=True)
    t_start = time.perf_counter()
    if spec["search"] == "bayes":
        rows = _run_bayes(spec, cache, address=address, workers=workers, serial=serial, log=log)
        return {"rows": rows, "seconds": time.perf_counter() - t_start, "engine": "ray"}
    points = grid_points(spec) if spec["search"] == "grid" else random_points(spec)
    rows, todo, paths = {}, [], []
    for i, p in enumerate(points):
        try:
            key = point_key(spec, p)
        except InputError:
            key = None
        path = os.path.join(cache, f"{key}.json") if key else None
        paths.append(path)
        if path and os.path.isfile(path):
            with open(path, encoding="utf-8") as f:
                rows[i] = json.load(f)
        else:
            todo.append(i)
    log(f"sweep {spec['name']!r}: {len(points)} points, {len(points) - len(todo)} cached, "
        f"{len(todo)} to compute")
    bar = Progress(len(points), "sweep", unit="point", quiet=not progress)
    bar.update(len(points) - len(todo))
    engine = {"engine": "serial" if serial else "ray"}
    try:  # the bar's line ends also when the sweep stops with an error
        if serial:
            for i in todo:
                rows[i] = evaluate_point(spec, points[i], cache)
                bar.update()
        elif todo:
            import ray
            with ray_cluster(address, workers) as facts:
                engine.update(facts)
                engine.setdefault("cluster_cpus", ray.cluster_resources().get("CPU"))
                remote = ray.remote(num_cpus=spec["cpus_per_point"],
                                    num_gpus=spec.get("gpus_per_point", 0), max_retries=2)(_task)
                kc = os.path.join(out, "kernel_cache")
                futures = {remote.remote(spec, points[i], os.path.abspath(cache),
                                         spec["cpus_per_point"], os.path.abspath(kc)): i
                           for i in todo}
                pending = list(futures)
                failed = 0
                # points that run at once: the cluster's CPUs over each point's share
                slots = max(1, int((engine.get("cluster_cpus") or 1)
                                   // max(spec["cpus_per_point"], 1e-9)))
                bar.bar.set_postfix_str(f"running {min(len(pending), slots)}, failed 0")
                head = _HeadWatch()
                while pending:
                    ready, pending = ray.wait(pending, num_returns=1, timeout=1.0)
                    if head.lost():
                        raise _cluster_lost(address, "its head does not answer", cache, paths)
                    for ref in ready:
                        i = futures[ref]
                        try:
                            rows[i] = ray.get(ref)
                        except Exception as e:  # the task died even after the retries
                            if _lost(e):
                                raise _cluster_lost(address, f"{type(e).__name__}: this node's "
                                                    "raylet is gone", cache, paths) from None
                            rows[i] = {"point": points[i], "status": "failed",
                                       "error": f"worker failed: {type(e).__name__}: {e}"}
                        failed += rows[i]["status"] != "ok"
                        bar.update()
                    bar.bar.set_postfix_str(f"running {min(len(pending), slots)}, "
                                            f"failed {failed}")
    finally:
        bar.close()
    table = [rows[i] for i in range(len(points))]
    return {"rows": table, "seconds": time.perf_counter() - t_start, **engine}


def _cluster_lost(address, why, cache, paths) -> ClusterLost:
    done = sum(bool(p) and os.path.isfile(p) for p in paths)
    where = f"the Ray cluster at {address}" if address else "the embedded Ray cluster"
    return ClusterLost(f"lost {where} ({why}): the sweep stopped with {done} of {len(paths)} "
                       f"points cached in {cache}; restart the cluster and rerun the same "
                       "command to compute only the missing ones")


def _run_bayes(spec, cache, *, address, workers, serial, log):
    """Optuna's TPE sampler, one point at a time (ask → evaluate on Ray → tell)."""
    import optuna
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction=spec["direction"],
                                sampler=optuna.samplers.TPESampler(seed=spec["seed"]))
    rows = []
    if serial:
        return _bayes_trials(spec, cache, study, rows, address=address, workers=workers,
                             serial=serial, log=log)
    with ray_cluster(address, workers):  # one cluster for all trials
        return _bayes_trials(spec, cache, study, rows, address=address, workers=workers,
                             serial=serial, log=log)


def _bayes_trials(spec, cache, study, rows, *, address, workers, serial, log):
    import optuna
    for _ in range(spec["samples"]):
        trial = study.ask()
        values = {}
        for key, v in spec["axes"].items():
            if isinstance(v, list):
                values[key] = trial.suggest_categorical(key, v)
            elif v.get("integer"):
                values[key] = trial.suggest_int(key, int(v["low"]), int(v["high"]),
                                                log=bool(v.get("log")))
            else:
                values[key] = trial.suggest_float(key, float(v["low"]), float(v["high"]),
                                                  log=bool(v.get("log")))
        sub = {**spec, "search": "grid", "axes": {k: [x] for k, x in values.items()}}
        res = run_sweep(sub, os.path.dirname(cache), address=address, workers=workers,
                        serial=serial, progress=False)["rows"][0]
        rows.append(res)
        if res["status"] == "ok":
            study.tell(trial, res[spec["optimise"]])
        else:
            study.tell(trial, state=optuna.trial.TrialState.FAIL)
        log(f"  trial {len(rows)}: {values} → {res.get(spec['optimise'], res.get('error'))}")
    return rows
