"""Design-space sweeps (``catadioptric sweep``) on Ray: grid, random or Bayesian (Optuna)
search over any key of the scene file, with named objectives.

A sweep file (TOML)::

    [sweep]
    name = "device design"
    search = "grid"            # grid | random | bayes
    samples = 16               # random / bayes: number of points
    seed = 0
    scene = "scene.toml"       # optional base scene file (relative to the sweep file)
    objectives = ["field_homogeneity", "crosstalk_outer_ring", "power_on_object"]
    optimise = "crosstalk_outer_ring"   # bayes: the objective to …
    direction = "minimize"               # … minimize or maximize (default: the objective's own)
    cpus_per_point = 1
    gpus_per_point = 0         # 1 on GPU nodes: one point per GPU (Ray sets CUDA_VISIBLE_DEVICES)

    [grid]                     # search = grid: lists of values per key
    "optics.mirror_alpha" = [0.1, 0.2, 0.3]
    "device.focal_length_mm" = [35.0, 50.0, 75.0]

    [space]                    # random / bayes: {low, high, log} ranges or lists of choices
    "optics.mirror_alpha" = { low = 0.05, high = 0.5, log = true }

    [fixed]                    # applied to every point
    "camera.resolution" = 48

    [objective_settings]       # see OBJECTIVES
    radius_mm = 10.0
    spp = 64

Every point is a pure function of its configuration (the scene configuration after the
point's keys, the objectives and their settings): it is cached under a content hash of that
and the package version in ``DIR/points/<hash>.json``, written by the worker that computed
it (atomically), so a driver killed with SIGKILL loses no finished point and a rerun computes
only the missing ones. A point whose configuration is invalid is recorded as failed with its
error, and the sweep goes on; a point whose worker dies is retried by Ray (twice).

Execution: an embedded local Ray cluster sized to the machine's cores (``ray.init``:
nothing to start by hand, nothing left running after it), or an existing cluster
(``--address auto`` or ``HOST:PORT``: start one with ``ray start --head`` on one node and
``ray start --address=HEAD:6379`` on the others): a lost worker node's points are rerun on
the others; a lost head stops the sweep with a one-line error (exit code 2), the finished
points cached for the rerun. Each task sets Dr.Jit's thread count to its CPU share and uses
its own kernel-cache directory. Results: ``DIR/results.csv`` (one row
per point: configuration columns, objectives, seconds, status) and ``DIR/results.json``;
charts: Pareto fronts and one-parameter slices with error bars.
"""
from __future__ import annotations

import contextlib
import copy
import hashlib
import itertools
import json
import math
import os
import subprocess
import sys
import time
import tomllib

import numpy as np

from catadioptric.simulator.errors import InputError

SECTIONS = ("device", "optics", "basis", "camera", "projector", "render", "pcb")
SEARCHES = ("grid", "random", "bayes")
OBJECTIVE_DEFAULTS = {"radius_mm": 10.0, "spp": 64, "field_resolution": 32, "seeds": 2,
                      "accuracy_resolution": 48, "series_spp": 128}


# ---------------------------------------------------------------------------------------
# objectives: each takes (cfg, settings) and returns {name: value} (and "<name>_se")
# ---------------------------------------------------------------------------------------
def _geometry_optics(cfg):
    from catadioptric.simulator.device import DeviceOptics
    from catadioptric.simulator.geometry import DeviceGeometry
    from catadioptric.simulator.validation import scaled_optics
    g = DeviceGeometry(**cfg["device"])
    optics = DeviceOptics.from_dict(cfg["optics"])
    if "lens_radius_mm" not in cfg["optics"] and optics.lens_radius_mm < g.rim_radius_mm:
        optics = scaled_optics(optics, g)  # a lens that covers the rim, same field of view
    optics.check(g)
    return g, optics


def obj_field(cfg, s):
    """Field homogeneity (irradiance at the object's edge over the centre) and the share of
    the projector's power on the object: the mean over ``seeds`` renders, with its SE."""
    from catadioptric.simulator.validation import field_profile
    g, optics = _geometry_optics(cfg)
    runs = [field_profile(g, optics, resolution=s["field_resolution"], spp=s["spp"],
                          samples=2, object_radius_mm=min(s["radius_mm"], g.hole_radius_mm),
                          radius_mm=g.hole_radius_mm, seed=k) for k in range(max(2, s["seeds"]))]
    out = {}
    for name, key in (("field_homogeneity", "relative_at_object_edge"),
                      ("power_on_object", "efficiency")):
        v = np.array([r[key] for r in runs])
        out[name] = float(v.mean())
        out[name + "_se"] = float(v.std(ddof=1) / math.sqrt(v.size))
    return out


def obj_crosstalk(cfg, s):
    from catadioptric.simulator.patterns import BasisPatterns
    from catadioptric.simulator.validation import calibration_check
    g, optics = _geometry_optics(cfg)
    basis = BasisPatterns.regular(g, m=cfg["basis"]["m"], delta_deg=cfg["basis"]["delta_deg"])
    outer = [int(np.argmax(basis.theta))]
    kw = dict(method="camera", caps=outer, spp=max(8, s["spp"] // 4),
              seeds=tuple(range(1, s["seeds"] + 1)))
    one = calibration_check(g, optics, basis, mirror_scatters=1, **kw)
    full = calibration_check(g, optics, basis, **kw)
    r1, rn = one["ratio"][0], full["ratio"][0]
    se = rn / r1 * math.hypot(one["se"][0] / r1, full["se"][0] / rn)
    return {"crosstalk_outer_ring": rn / r1 - 1, "crosstalk_outer_ring_se": se,
            "calibrated_error": full["max_abs_relative_difference"],
            "calibrated_error_se": full["se"][0]}


def obj_parallax(cfg, s):
    from catadioptric.simulator.validation import parallax
    g, _ = _geometry_optics(cfg)
    p = parallax(g, radii_mm=(s["radius_mm"],))
    return {"parallax_deg": p["max_deg"][0], "parallax_rms_deg": p["rms_deg"][0]}


def obj_basis(cfg, s):
    from catadioptric.simulator.geometry import DeviceGeometry
    from catadioptric.simulator.patterns import BasisPatterns

    from .stability.basis import SMOOTH_PATTERNS, band_coverage, truncation_error
    g = DeviceGeometry(**cfg["device"])
    b = BasisPatterns.regular(g, m=cfg["basis"]["m"], delta_deg=cfg["basis"]["delta_deg"])
    return {"band_coverage": band_coverage(b),
            "truncation_error": float(np.mean([truncation_error(b, f)
                                               for f in SMOOTH_PATTERNS.values()]))}


def obj_accuracy(cfg, s):
    """Cross-validated accuracy (5 folds) of uniform light, FDA (all discriminants), PCA
    (3), forward selection (4 images), with the series' time and worst-class noise."""
    from catadioptric.simulator.patterns import uniform_pattern

    from .outputs import se
    from .workflow import DemoSettings, Renderers, build_setup, method_accuracies
    c = copy.deepcopy(cfg)
    c["camera"]["resolution"] = s["accuracy_resolution"]
    rung = c["render"]["rung"] if c["render"]["rung"] in ("distant", "device") else "distant"
    setup = build_setup(c, rung=rung)
    settings = DemoSettings.from_scene(c, seed=1)
    rr = Renderers(setup, settings)
    t0 = time.perf_counter()
    a = rr.series(1, s["series_spp"]).render_basis()
    secs = time.perf_counter() - t0
    b = rr.series(2, s["series_spp"]).render_basis()
    m = setup.mask
    X = a.reshape(a.shape[0], -1).T[m]
    y = setup.y
    lab = setup.labels.ravel()[m]
    rel = np.abs(a - b).reshape(a.shape[0], -1).T[m] / np.sqrt(2)
    noise = max(float(np.sqrt(np.mean(rel[lab == k] ** 2)) / X[lab == k].mean())
                for k in np.unique(lab))
    U = rr.pattern(1, settings.emitter_samples).render([uniform_pattern()])[0].ravel()[m]
    acc = method_accuracies(X, y, U, shrinkage=settings.fda_shrinkage, seed=1,
                            n_splits=max(2, min(5, int(np.bincount(y).min()))))
    out = {f"accuracy_{k}": v for k, v in acc.items()}
    for k in list(out):
        out[k + "_se"] = se(out[k], y.size)
    return {**out, "series_seconds": secs, "series_noise": noise}


OBJECTIVES = {  # objective name → the function that computes it (several at once)
    "field_homogeneity": obj_field, "power_on_object": obj_field,
    "crosstalk_outer_ring": obj_crosstalk, "calibrated_error": obj_crosstalk,
    "parallax_deg": obj_parallax, "band_coverage": obj_basis, "truncation_error": obj_basis,
    "accuracy_uniform": obj_accuracy, "accuracy_fda": obj_accuracy,
    "accuracy_pca_3": obj_accuracy, "accuracy_fs_4": obj_accuracy,
    "series_seconds": obj_accuracy, "series_noise": obj_accuracy,
}


# ---------------------------------------------------------------------------------------
# the sweep file
# ---------------------------------------------------------------------------------------
def _fail(path, msg):
    raise InputError(f"{path}: {msg}")


def load_sweep(path: str) -> dict:
    """Read and validate a sweep file; every error is one line naming the file and key, and
    comes before anything runs."""
    from .config import ConfigError, load_scene_config
    if not os.path.isfile(path):
        raise InputError(f"sweep file not found: {path}")
    try:
        with open(path, "rb") as f:
            raw = tomllib.loads(f.read().decode("utf-8"))
    except UnicodeDecodeError:
        _fail(path, "not a text (UTF-8) TOML file")
    except tomllib.TOMLDecodeError as e:
        _fail(path, f"not valid TOML ({e})")
    unknown = set(raw) - {"sweep", "grid", "space", "fixed", "objective_settings"}
    if unknown:
        _fail(path, f"unknown section(s) {sorted(unknown)}")
    sw = dict(raw.get("sweep", {}))
    known = {"name", "search", "samples", "seed", "scene", "objectives", "optimise",
             "direction", "cpus_per_point", "gpus_per_point"}
    if set(sw) - known:
        _fail(path, f"unknown key(s) in [sweep]: {sorted(set(sw) - known)}")
    search = sw.get("search", "grid")
    if search not in SEARCHES:
        _fail(path, f"[sweep] search = {search!r}: must be one of {list(SEARCHES)}")
    objectives = sw.get("objectives")
    if not isinstance(objectives, list) or not objectives:
        _fail(path, "[sweep] objectives must be a non-empty list of names")
    bad = [o for o in objectives if o not in OBJECTIVES]
    if bad:
        _fail(path, f"unknown objective(s) {bad}; known: {sorted(OBJECTIVES)}")
    base = os.path.dirname(os.path.abspath(path))
    scene = sw.get("scene")
    if scene is not None:
        scene = scene if os.path.isabs(scene) else os.path.join(base, scene)
    try:
        cfg = load_scene_config(scene)
    except ConfigError as e:
        _fail(path, f"[sweep] scene: {e}")
    axes = raw.get("grid" if search == "grid" else "space", {})
    if not axes:
        _fail(path, f"[{'grid' if search == 'grid' else 'space'}] is empty: nothing to sweep")
    for key, values in axes.items():
        _check_key(path, cfg, key)
        if search == "grid":
            if not isinstance(values, list) or not values:
                _fail(path, f"[grid] {key}: must be a non-empty list of values")
        elif not (isinstance(values, list) and values) and not (
                isinstance(values, dict) and {"low", "high"} <= set(values)
                and set(values) <= {"low", "high", "log", "integer"}
                and values["low"] < values["high"]):
            _fail(path, f"[space] {key}: a non-empty list of choices, or "
                        "{{low, high[, log, integer]}} with low < high")
    fixed = raw.get("fixed", {})
    for key in fixed:
        _check_key(path, cfg, key)
    settings = {**OBJECTIVE_DEFAULTS, **raw.get("objective_settings", {})}
    if set(settings) - set(OBJECTIVE_DEFAULTS):
        _fail(path, f"[objective_settings]: unknown key(s) "
                    f"{sorted(set(settings) - set(OBJECTIVE_DEFAULTS))}")
    samples = sw.get("samples", 16)
    if search != "grid" and not (isinstance(samples, int) and samples >= 1):
        _fail(path, f"[sweep] samples = {samples!r}: must be an integer >= 1")
    optimise = sw.get("optimise", objectives[0])
    if search == "bayes" and optimise not in objectives:
        _fail(path, f"[sweep] optimise = {optimise!r} is not among the objectives")
    direction = sw.get("direction", DIRECTIONS.get(optimise, "minimize"))
    if direction not in ("minimize", "maximize"):
        _fail(path, f"[sweep] direction = {direction!r}: minimize or maximize")
    cpus = sw.get("cpus_per_point", 1)
    if not (isinstance(cpus, (int, float)) and cpus > 0):
        _fail(path, "[sweep] cpus_per_point must be > 0")
    gpus = sw.get("gpus_per_point", 0)
    if not (isinstance(gpus, (int, float)) and gpus >= 0):
        _fail(path, "[sweep] gpus_per_point must be >= 0")
    spec = {"file": os.path.abspath(path), "name": sw.get("name", os.path.basename(path)),
            "search": search, "samples": samples, "seed": int(sw.get("seed", 0)),
            "scene": scene, "objectives": objectives, "optimise": optimise,
            "direction": direction, "axes": axes, "fixed": fixed, "settings": settings,
            "cpus_per_point": cpus, "gpus_per_point": gpus, "base_config": cfg}
    if search == "grid":
        n = math.prod(len(v) for v in axes.values())
        if n == 0:
            _fail(path, "[grid] has no points")
    return spec


def _check_key(path, cfg, key):
    section, _, name = key.partition(".")
    if section not in SECTIONS or not name:
        _fail(path, f"key {key!r}: expected '<section>.<key>' with a section of {list(SECTIONS)}")
    if section in ("optics", "pcb"):
        from catadioptric.scenes.pcb import PCBParams
        from catadioptric.simulator.device import DeviceOptics
        import dataclasses
        cls = DeviceOptics if section == "optics" else PCBParams
        if name not in {f.name for f in dataclasses.fields(cls)}:
            _fail(path, f"key {key!r}: unknown {section} key {name!r}")
    elif name not in cfg[section]:
        _fail(path, f"key {key!r}: unknown key {name!r} in [{section}]; expected one of "
                    f"{sorted(cfg[section])}")


def point_config(spec, values: dict) -> dict:
    """The scene configuration of one point (fixed keys, then the point's), validated. The
    lens follows the mirror — radius 1.05 × rim, focal length 3 × rim, the default's ratios
    (as ``validate-geometry`` does for other f) — unless the lens keys are given."""
    from catadioptric.simulator.device import DeviceOptics
    from catadioptric.simulator.geometry import DeviceGeometry
    from catadioptric.simulator.validation import scaled_optics

    from .config import check
    cfg = copy.deepcopy(spec["base_config"])
    given = set(cfg["optics"])
    for key, v in {**spec["fixed"], **values}.items():
        section, _, name = key.partition(".")
        if section == "pcb":
            if cfg["object"]["kind"] != "pcb":
                raise InputError(f"{key}: the scene's object is not the built-in PCB")
            cfg["object"]["params"][name] = v
        else:
            cfg[section][name] = v
            if section == "optics":
                given.add(name)
    if not given & {"lens_radius_mm", "lens_focal_length_mm"}:
        try:
            g = DeviceGeometry(**cfg["device"])
            o = scaled_optics(DeviceOptics.from_dict(cfg["optics"]), g)
            cfg["optics"].update(lens_radius_mm=o.lens_radius_mm,
                                 lens_focal_length_mm=o.lens_focal_length_mm)
        except ValueError:
            pass  # check() below names the problem
    return check(cfg, "sweep point")


def grid_points(spec) -> list[dict]:
    keys = list(spec["axes"])
    return [dict(zip(keys, combo)) for combo in itertools.product(*spec["axes"].values())]


def random_points(spec) -> list[dict]:
    rng = np.random.default_rng(spec["seed"])
    out = []
    for _ in range(spec["samples"]):
        p = {}
        for key, v in spec["axes"].items():
            if isinstance(v, list):
                p[key] = v[int(rng.integers(len(v)))]
            else:
                lo, hi = float(v["low"]), float(v["high"])
                x = (math.exp(rng.uniform(math.log(lo), math.log(hi))) if v.get("log")
                     else rng.uniform(lo, hi))
                p[key] = int(round(x)) if v.get("integer") else float(x)
        out.append(p)
    return out


def point_key(spec, values) -> str:
    """Content hash of a point: its configuration, objectives, settings, the version."""
    from catadioptric.simulator import __version__
    cfg = point_config(spec, values)
    blob = json.dumps({"config": cfg, "objectives": sorted(spec["objectives"]),
                       "settings": spec["settings"], "version": __version__},
                      sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:20]


def evaluate_point(spec, values, cache_dir: str | None = None) -> dict:
    """Compute one point's objectives (a pure function of its configuration); with
    ``cache_dir``, the result is written there atomically under its key."""
    from catadioptric.simulator.io import write_json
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


# ---------------------------------------------------------------------------------------
# running on Ray
# ---------------------------------------------------------------------------------------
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
    """A Ray task: Dr.Jit's thread count = the task's CPU share, its own kernel cache."""
    if "drjit" not in sys.modules:
        os.environ["DRJIT_CACHE_DIR"] = _worker_slot(kernel_cache_root)
    from catadioptric.simulator.runtime import dr
    dr.set_thread_count(max(1, int(round(cpus))))
    return evaluate_point(spec, values, cache_dir)


_REAPER = r"""
import os, signal, sys, time
driver, marker, me = int(sys.argv[1]), sys.argv[2].encode(), os.getpid()


def stat(p):
    try:
        with open(f"/proc/{p}/stat") as f:
            rest = f.read().rsplit(")", 1)[1].split()
        return int(rest[1]), rest[19]  # parent pid, start time (ticks since boot)
    except (OSError, IndexError, ValueError):
        return None


def carries_marker(p):
    try:
        with open(f"/proc/{p}/environ", "rb") as f:
            return marker in f.read().split(b"\0")
    except OSError:
        return False


# While the driver lives, remember its descendants (GCS, raylet, Ray's agents, workers) by
# pid and start time: Ray's agents rename themselves (setproctitle), which can overwrite
# the environment that carries the marker, so the marker alone misses them.
known = {}
while os.getppid() == driver:  # re-parented once the driver is gone (even by SIGKILL)
    procs = {int(p): stat(p) for p in os.listdir("/proc") if p.isdigit()}
    tree = {driver}
    grew = True
    while grew:
        grew = False
        for p, st in procs.items():
            if st and st[0] in tree and p not in tree and p != me:
                tree.add(p)
                known[p] = st[1]
                grew = True
    time.sleep(0.5)
for _ in range(3):
    for p in os.listdir("/proc"):
        if not p.isdigit() or int(p) == me:
            continue
        st = stat(p)
        ours = (st is not None and known.get(int(p)) == st[1]) or carries_marker(p)
        if ours:
            try:
                os.kill(int(p), signal.SIGKILL)
            except OSError:
                pass
    time.sleep(0.5)
"""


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
            reaper = subprocess.Popen([sys.executable, "-c", _REAPER, str(os.getpid()), marker],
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
    from .progress import Progress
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


# ---------------------------------------------------------------------------------------
# results
# ---------------------------------------------------------------------------------------
def write_results(out: str, spec, result) -> dict:
    import csv

    from catadioptric.simulator.io import atomic_path, write_json
    keys = list(spec["axes"])
    objs = []
    for o in spec["objectives"]:
        objs.append(o)
        if any(o + "_se" in r for r in result["rows"]):
            objs.append(o + "_se")
    header = keys + objs + ["seconds", "status", "error"]
    with atomic_path(os.path.join(out, "results.csv"), suffix=".csv") as tmp:
        with open(tmp, "w", newline="", encoding="utf-8") as f:
            w = csv.writer(f)
            w.writerow(header)
            for r in result["rows"]:
                w.writerow([r["point"].get(k) for k in keys] + [r.get(o) for o in objs]
                           + [r.get("seconds"), r.get("status"), r.get("error", "")])
    summary = {"sweep": {k: v for k, v in spec.items() if k != "base_config"},
               "rows": result["rows"], "seconds": result["seconds"],
               "engine": {k: v for k, v in result.items() if k not in ("rows", "seconds")},
               "failed": sum(r["status"] != "ok" for r in result["rows"])}
    summary["charts"] = charts(out, spec, result["rows"])
    write_json(os.path.join(out, "results.json"), summary)
    return summary


def pareto(points, directions) -> list[int]:
    """Indices of the non-dominated points (each objective minimised or maximised)."""
    P = np.array([[v if d == "minimize" else -v for v, d in zip(p, directions)] for p in points])
    keep = []
    for i, p in enumerate(P):
        if not any(np.all(q <= p) and np.any(q < p) for j, q in enumerate(P) if j != i):
            keep.append(i)
    return keep


DIRECTIONS = {"field_homogeneity": "maximize", "power_on_object": "maximize",
              "crosstalk_outer_ring": "minimize", "calibrated_error": "minimize",
              "parallax_deg": "minimize", "band_coverage": "maximize",
              "truncation_error": "minimize", "accuracy_uniform": "maximize",
              "accuracy_fda": "maximize", "accuracy_pca_3": "maximize",
              "accuracy_fs_4": "maximize", "series_seconds": "minimize",
              "series_noise": "minimize"}


SHORT = {"focal_length_mm": "f", "mirror_alpha": "α", "hole_radius_mm": "hole",
         "delta_deg": "δ", "rim_radius_mm": "rim"}


def _short(key: str) -> str:
    last = key.split(".")[-1]
    return SHORT.get(last, last)


def _pareto_chart(path, spec, ok, a, b, colour):
    """Objective b against a (colour: a third), ± 1 SE bars where measured, the Pareto
    front in red with its points labelled by their configuration."""
    from .figures import _save, plt
    keys = list(spec["axes"])
    fig, ax = plt.subplots(figsize=(7, 5))
    pts = [(r[a], r[b]) for r in ok]
    front = pareto(pts, [DIRECTIONS.get(a, "minimize"), DIRECTIONS.get(b, "minimize")])
    ax.errorbar([p[0] for p in pts], [p[1] for p in pts],
                xerr=[r.get(a + "_se", 0) for r in ok], yerr=[r.get(b + "_se", 0) for r in ok],
                fmt="none", ecolor="0.7", lw=0.8, zorder=1)
    c = [r[colour] for r in ok] if colour else None
    sc = ax.scatter([p[0] for p in pts], [p[1] for p in pts], s=25, zorder=2,
                    **({"c": c, "cmap": "viridis"} if c is not None else {}))
    if c is not None:
        fig.colorbar(sc, ax=ax, label=colour)
    fr = sorted(front, key=lambda i: pts[i][0])
    # the front's points ringed and joined: a front of one point is drawn too
    ax.plot([pts[i][0] for i in fr], [pts[i][1] for i in fr], "r-", lw=1, marker="o", ms=9,
            mfc="none", zorder=3, label=f"Pareto front ({len(fr)} point{'s' * (len(fr) != 1)})")
    for n, i in enumerate(fr):
        ax.annotate(", ".join(f"{_short(k)}={ok[i]['point'][k]:g}" for k in keys), pts[i],
                    xytext=(4, 6 if n % 2 else -10), textcoords="offset points", fontsize=7)
    ax.set(xlabel=f"{a} ({DIRECTIONS.get(a, 'minimize')})",
           ylabel=f"{b} ({DIRECTIONS.get(b, 'minimize')})", title=spec["name"])
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return _save(fig, path)


def charts(out, spec, rows) -> list[str]:
    from .figures import _save, plt
    ok = [r for r in rows if r["status"] == "ok"]
    files = []
    if not ok:
        return files
    objs = spec["objectives"]
    keys = list(spec["axes"])
    # one-parameter slices: each objective against each key (others as colours)
    fig, axes = plt.subplots(len(objs), len(keys), figsize=(4.2 * len(keys), 3.2 * len(objs)),
                             squeeze=False)
    for i, o in enumerate(objs):
        for j, k in enumerate(keys):
            ax = axes[i][j]
            others = [kk for kk in keys if kk != k]
            groups = {}
            for r in ok:
                groups.setdefault(tuple(r["point"].get(x) for x in others), []).append(r)
            xs_all = sorted({r["point"][k] for r in ok})
            span = (xs_all[-1] - xs_all[0]) or 1.0
            ng = len(groups)
            for n, (g, rs) in enumerate(sorted(groups.items(), key=lambda t: str(t[0]))):
                rs = sorted(rs, key=lambda r: r["point"][k])
                # groups side by side (a small offset along x) and in their own marker, so
                # that a line equal to another (an objective that ignores a key) stays seen
                dx = (n - (ng - 1) / 2) * 0.012 * span
                ax.errorbar([r["point"][k] + dx for r in rs], [r[o] for r in rs],
                            yerr=[r.get(o + "_se", 0) for r in rs], fmt="-",
                            marker="osD^v<>ph*"[n % 10], ms=3.5, capsize=2, alpha=0.85,
                            label=", ".join(f"{x.split('.')[-1]}={v}" for x, v in zip(others, g))
                            if others else None, color=f"C{n % 10}")
            ax.set(xlabel=k, ylabel=o)
            ax.grid(alpha=0.3)
            if others and i == 0:  # one legend per column: its colours mean its groups
                ax.legend(fontsize=6, title="lines: " + ", ".join(_short(x) for x in others),
                          title_fontsize=6)
    fig.tight_layout()
    files.append(_save(fig, os.path.join(out, "slices.png")))
    # Pareto fronts: the first two objectives (the third as colour), and time against
    # the first error or accuracy objective where the sweep measures time
    if len(objs) >= 2:
        files.append(_pareto_chart(os.path.join(out, "pareto.png"), spec, ok, objs[0],
                                   objs[1], objs[2] if len(objs) >= 3 else None))
    quality = [o for o in objs if o.startswith("accuracy") or "error" in o or "noise" in o]
    if "series_seconds" in objs and quality:
        files.append(_pareto_chart(os.path.join(out, "pareto_time.png"), spec, ok,
                                   "series_seconds", quality[0], None))
    return files
