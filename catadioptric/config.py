"""Scene files (TOML): the one place for the defaults, and validation at the boundary.

A scene file has optional sections; every key is optional and unknown keys are errors:

- ``[device]`` (the paraboloid, :class:`catadioptric.simulator.geometry.DeviceGeometry`), ``[optics]``
  (device rung, :class:`catadioptric.simulator.device.DeviceOptics`), ``[basis]`` (m caps of δ),
  ``[camera]``, ``[projector]``, ``[render]``;
- the object, one of: ``[pcb]`` (the built-in synthetic board, :class:`catadioptric.scenes.pcb.PCBParams`,
  every seed settable), ``[gerber]`` (a board from Gerber layers, :mod:`catadioptric.scenes.gerber`), or
  any number of ``[[object]]`` entries (meshes with materials and labels,
  :mod:`catadioptric.scenes.objects`). None of them: the built-in PCB;
- ``description``: free text (what the scene is for).

:data:`DEFAULTS` holds every default the application uses for the scene — the device
(f, hole), the basis (m, δ), the image (resolution, field), the render settings — taken from
the simulator's own defaults where it has them. Paths in the file are relative to it.
"""
from __future__ import annotations

import copy
import os

import tomllib

from catadioptric.simulator import checks as ck
from catadioptric.simulator.device import DeviceOptics
from catadioptric.simulator.errors import InputError
from catadioptric.simulator.geometry import DeviceGeometry
from catadioptric.simulator.patterns import DEFAULT_DELTA_DEG, DEFAULT_M

_G = DeviceGeometry()

DEFAULTS = {
    "device": {"focal_length_mm": _G.focal_length_mm, "hole_radius_mm": _G.hole_radius_mm,
               "rim_radius_mm": None},
    "basis": {"m": DEFAULT_M, "delta_deg": DEFAULT_DELTA_DEG},
    "optics": {},
    "camera": {"resolution": 96, "field_mm": 18.0, "exposure": 1.0, "full_well": 0.0,
               "read_noise": 0.0, "bit_depth": 0, "hdr_exposures": []},
    "projector": {"gamma": 1.0, "bits": 0, "true_gamma": None},
    # sample counts: spp / emitter_samples per-pattern renders (`render`, the demo's uniform
    # image), series_spp the one-pass basis series of demo, report and stability,
    # optical_spp / optical_emitter_samples the broad ± patterns of demo and stability (two
    # seeds of optical_spp/2 each: few light samples over many camera samples, see
    # catadioptric.workflow.DemoSettings); mirror_scatters the scattering events the
    # device rung's camera-side renders follow (the light tracer follows [optics]
    # mirror_bounces)
    "render": {"rung": "distant", "spp": 64, "emitter_samples": 16, "max_depth": 2,
               "envmap_width": 512, "series_spp": 1024, "optical_spp": 256,
               "optical_emitter_samples": 8, "label_supersample": 4, "mirror_scatters": 2},
}
RUNGS = ("distant", "local", "collimated", "device")
OBJECT_SECTIONS = ("pcb", "gerber", "object")
#: The largest image and basis the CLI renders without ``--force`` (see :func:`estimate`).
LIMITS = {"resolution": 2048, "m": 2000, "seconds": 3600.0, "memory_gb": 8.0}


class ConfigError(InputError):
    """A scene configuration is missing, unparsable, or has unknown or bad values."""


# the value checks are the simulator's own (simulator/checks.py): one set for every file
SCHEMA = {
    "device": {"focal_length_mm": ck.num(0, 1e4, open_lo=True),
               "hole_radius_mm": ck.num(0, 1e4),
               "rim_radius_mm": ck.num(0, 1e4, open_lo=True, optional=True)},
    "basis": {"m": ck.int_in(1, 100000),
              "delta_deg": ck.num(0, 180, open_lo=True, open_hi=True)},
    "camera": {"resolution": ck.int_in(4, 8192), "field_mm": ck.num(0, 1e3, open_lo=True),
               "exposure": ck.num(0, 1e12, open_lo=True), "full_well": ck.num(0, 1e12),
               "read_noise": ck.num(0, 1e6), "bit_depth": ck.int_in(0, 32),
               "hdr_exposures": ck.num_list(0, 1e6, open_lo=True)},
    "projector": {"gamma": ck.num(0.1, 10), "bits": ck.int_in(0, 16),
                  "true_gamma": ck.num(0.1, 10, optional=True)},
    "render": {"rung": ck.one_of(*RUNGS), "spp": ck.int_in(1, 1 << 20),
               "emitter_samples": ck.int_in(1, 4096), "max_depth": ck.int_in(2, 64),
               "envmap_width": ck.int_in(8, 1 << 15), "series_spp": ck.int_in(2, 1 << 20),
               "optical_spp": ck.int_in(2, 1 << 20),
               "optical_emitter_samples": ck.int_in(1, 4096),
               "label_supersample": ck.int_in(1, 16), "mirror_scatters": ck.int_in(1, 8)},
}


def check_section(cfg: dict, section: str, where: str) -> None:
    """Validate ``cfg[section]`` against :data:`SCHEMA` (one clear error naming the key)."""
    try:
        ck.check_fields(cfg[section], SCHEMA[section], f"{where}: [{section}]")
    except InputError as e:
        raise ConfigError(str(e)) from None
    if section == "render" and cfg["render"]["envmap_width"] % 2:
        raise ConfigError(f"{where}: [render] envmap_width must be even")


def check(cfg: dict, where: str = "scene") -> dict:
    """Validate a whole configuration (after defaults and overrides); returns it."""
    for section in SCHEMA:
        check_section(cfg, section, where)
    try:
        g = DeviceGeometry(**cfg["device"])
    except ValueError as e:
        raise ConfigError(f"{where}: [device] {e}") from None
    try:
        DeviceOptics.from_dict(cfg["optics"]).check(g)
    except (ValueError, TypeError) as e:
        raise ConfigError(f"{where}: [optics] {e}") from None
    return cfg


def _read_toml(path: str) -> dict:
    if not os.path.exists(path):
        raise ConfigError(f"scene file not found: {path}")
    if not os.path.isfile(path):
        raise ConfigError(f"scene file is not a regular file: {path}")
    try:
        with open(path, "rb") as f:
            raw = f.read()
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a text (UTF-8) TOML file") from None
    except OSError as e:
        raise ConfigError(f"{path}: cannot read ({e.strerror})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not valid TOML ({e})") from None


def load_scene_config(path: str | None = None) -> dict:
    """A validated configuration: the scene file ``path`` (None: the defaults and the
    built-in PCB) over :data:`DEFAULTS`. The object goes to ``cfg["object"]``:
    ``{"kind": "pcb"|"gerber"|"meshes", ...}`` (normalised by :mod:`scenes`)."""
    from catadioptric.scenes import normalise_object

    cfg = copy.deepcopy(DEFAULTS)
    cfg["description"] = ""
    user = {} if path is None else _read_toml(path)
    where = path or "defaults"
    base = os.path.dirname(os.path.abspath(path)) if path else os.getcwd()
    objects = {k: user.pop(k) for k in OBJECT_SECTIONS if k in user}
    if len(objects) > 1:
        raise ConfigError(f"{where}: give one object: [pcb], [gerber] or [[object]] entries, "
                          f"not {sorted(objects)}")
    if "description" in user:
        if not isinstance(user["description"], str):
            raise ConfigError(f"{where}: description must be a string")
        cfg["description"] = user.pop("description")
    given = {}
    for section, values in user.items():
        if section not in cfg:
            raise ConfigError(f"{where}: unknown section [{section}]; expected one of "
                              f"{sorted(list(cfg) + list(OBJECT_SECTIONS))}")
        if not isinstance(values, dict):
            raise ConfigError(f"{where}: [{section}] must be a table")
        if section == "optics":
            cfg["optics"] = dict(values)
            continue
        for key, value in values.items():
            if key not in cfg[section]:
                raise ConfigError(f"{where}: unknown key '{key}' in [{section}]; expected one "
                                  f"of {sorted(cfg[section])}")
            cfg[section][key] = value
            given.setdefault(section, []).append(key)
    kind, spec = next(iter(objects.items())) if objects else ("pcb", {})
    try:
        cfg["object"] = normalise_object(kind, spec, base=base)
    except (ValueError, TypeError) as e:
        raise ConfigError(f"{where}: {e}") from None
    cfg["scene_file"] = os.path.abspath(path) if path else None
    cfg["scene_file_keys"] = {k: sorted(v) for k, v in given.items()}
    return check(cfg, where)


def source_of(cfg: dict, section: str, key: str, overridden: bool = False) -> str:
    """Where a setting's value came from: ``"flag"``, ``"scene file"`` or ``"default"``."""
    if overridden:
        return "flag"
    return ("scene file" if key in cfg.get("scene_file_keys", {}).get(section, ())
            else "default")


def override(cfg: dict, section: str, key: str, value, where: str) -> None:
    """Set ``cfg[section][key]`` from a command-line flag (None: leave it) and revalidate."""
    if value is None:
        return
    cfg[section][key] = value
    check(cfg, where)


def estimate(cfg: dict, *, images: int, spp: int, one_pass: bool,
             rung: str | None = None) -> dict:
    """Rough time [s] and memory [GB] of a render on 2 CPU cores (from the benchmarks and
    the demo, AMD EPYC and Intel Xeon, 2 cores, which differ by ≈ 2×): on the distant and
    local rungs ≈ 1.6·10⁷ cap samples/s in one pass and ≈ 2·10⁷ camera samples × emitter
    samples per second per pattern; on the device and collimated rungs (camera side) ≈ 3·10⁶
    and ≈ 10⁶ (the demo on the device rung, 96², AMD EPYC: 4.3·10⁶ and 1.3·10⁶). ``rung``:
    the rung rendered (default: the scene's). Memory: the images, float32, plus a block of
    ≈ 1 GB."""
    n = cfg["camera"]["resolution"] ** 2
    device = (rung or cfg["render"]["rung"]) in ("device", "collimated")
    if one_pass:
        seconds = n * spp * images / (3e6 if device else 1.6e7)
    else:
        seconds = n * spp * images * cfg["render"]["emitter_samples"] / (1e6 if device else 2e7)
    memory = 4.0 * n * images * 3 / 1e9 + 1.0
    return {"seconds": seconds, "memory_gb": memory}


def object_summary(cfg: dict) -> str:
    o = cfg["object"]
    if o["kind"] == "meshes":
        return f"{len(o['objects'])} mesh object(s)"
    return o["kind"]


__all__ = ["DEFAULTS", "ConfigError", "load_scene_config", "check", "override", "estimate",
           "LIMITS", "RUNGS"]
