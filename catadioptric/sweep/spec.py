"""The sweep file (TOML): read and validated at the boundary, and the points it defines
(grid or random; Bayesian points come from Optuna in :mod:`.engine`)."""
from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import os
import tomllib

import numpy as np

from catadioptric.simulator.errors import InputError

from catadioptric.pipeline.settings import DEFAULTS
from .objectives import DIRECTIONS, OBJECTIVES, OBJECTIVE_DEFAULTS, ObjectiveSettings


SECTIONS = ("device", "optics", "basis", "camera", "projector", "render", "pcb")
SEARCHES = ("grid", "random", "bayes")


def _fail(path, msg):
    raise InputError(f"{path}: {msg}")


def load_sweep(path: str) -> dict:
    """Read and validate a sweep file; every error is one line naming the file and key, and
    comes before anything runs."""
    from catadioptric.pipeline.settings import ConfigError, load_scene_config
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
    given = raw.get("objective_settings", {})
    if set(given) - set(OBJECTIVE_DEFAULTS):
        _fail(path, f"[objective_settings]: unknown key(s) "
                    f"{sorted(set(given) - set(OBJECTIVE_DEFAULTS))}")
    try:
        settings = ObjectiveSettings(**given)
    except InputError as e:
        _fail(path, str(e))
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
    if section == "pcb":
        from catadioptric.scenes.pcb import PCBParams
        fields = [f.name for f in dataclasses.fields(PCBParams)]
    else:
        fields = list(DEFAULTS[section])
    if name not in fields:
        _fail(path, f"key {key!r}: unknown key {name!r} in [{section}]; expected one of "
                    f"{sorted(fields)}")


def point_config(spec, values: dict):
    """The scene configuration of one point (fixed keys, then the point's), validated
    (:class:`catadioptric.pipeline.settings.SceneConfig`). The lens follows the mirror — radius 1.05 ×
    rim, focal length 3 × rim, the default's ratios (as ``validate-geometry`` does for
    other f) — unless the lens keys are given."""
    from catadioptric.simulator.optics.device import scaled_optics

    cfg = spec["base_config"]
    sections, pcb = {}, {}
    for key, v in {**spec["fixed"], **values}.items():
        section, _, name = key.partition(".")
        (pcb if section == "pcb" else sections.setdefault(section, {}))[name] = v
    if pcb:
        cfg = cfg.replace_object(where="sweep point", **pcb)
    lens = {"lens_radius_mm", "lens_focal_length_mm"}
    if not (cfg.given("optics") | set(sections.get("optics", {}))) & lens:
        try:
            g = cfg.section("device", where="sweep point", **sections.get("device", {}))
            o = scaled_optics(cfg.section("optics", where="sweep point",
                                          **sections.get("optics", {})), g)
            sections.setdefault("optics", {}).update(lens_radius_mm=o.lens_radius_mm,
                                                     lens_focal_length_mm=o.lens_focal_length_mm)
        except (ValueError, TypeError):  # ConfigError is a ValueError
            pass  # replace() below names the problem
    return cfg.replace(where="sweep point", **sections)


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
    blob = json.dumps({"config": cfg.to_dict(), "objectives": sorted(spec["objectives"]),
                       "settings": dataclasses.asdict(spec["settings"]),
                       "version": __version__},
                      sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:20]
