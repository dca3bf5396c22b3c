"""Scene configuration files (TOML), validated at the boundary with clear errors."""
from __future__ import annotations

import copy
import os
import tomllib

DEFAULTS = {
    "device": {"focal_length_mm": 50.0, "hole_radius_mm": 13.0, "rim_radius_mm": None},
    "basis": {"m": 60, "delta_deg": 15.0},
    "pcb": {},
    "optics": {},
    "camera": {"resolution": 96, "field_mm": 18.0, "exposure": 1.0, "full_well": 0.0,
               "read_noise": 0.0, "bit_depth": 0, "hdr_exposures": []},
    "projector": {"gamma": 1.0, "bits": 0},
    "render": {"spp": 64, "emitter_samples": 16, "max_depth": 2, "envmap_width": 512},
}


class ConfigError(ValueError):
    """A scene configuration is missing, unparsable, or has unknown or bad values."""


def load_scene_config(path: str | None = None) -> dict:
    """Read a TOML scene config over the defaults; unknown sections/keys are errors."""
    cfg = copy.deepcopy(DEFAULTS)
    if path is None:
        return cfg
    if not os.path.isfile(path):
        raise ConfigError(f"scene config not found: {path}")
    try:
        with open(path, "rb") as f:
            user = tomllib.load(f)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not valid TOML ({e})") from None
    for section, values in user.items():
        if section not in cfg:
            raise ConfigError(f"{path}: unknown section [{section}]; expected one of "
                              f"{sorted(cfg)}")
        if not isinstance(values, dict):
            raise ConfigError(f"{path}: [{section}] must be a table")
        if section in ("pcb", "optics"):
            # validated by the dataclass itself (device rungs: simulator.device.DeviceOptics)
            if section == "pcb":
                from scenes.pcb import PCBParams as cls
            else:
                from simulator.device import DeviceOptics as cls
            try:
                cls.from_dict(values)
            except (ValueError, TypeError) as e:
                raise ConfigError(f"{path}: [{section}] {e}") from None
            cfg[section] = dict(values)
            continue
        for key, value in values.items():
            if key not in cfg[section]:
                raise ConfigError(f"{path}: unknown key '{key}' in [{section}]; expected one of "
                                  f"{sorted(cfg[section])}")
            cfg[section][key] = value
    _check(cfg, path)
    return cfg


def _check(cfg, path):
    def need(cond, section, key, what):
        if not cond:
            raise ConfigError(f"{path}: [{section}] {key} = {cfg[section][key]!r}: {what}")

    def is_int(v):
        return isinstance(v, int) and not isinstance(v, bool)

    c, r, p = cfg["camera"], cfg["render"], cfg["projector"]
    need(is_int(c["resolution"]) and 4 <= c["resolution"] <= 8192, "camera", "resolution",
         "must be an integer in [4, 8192]")
    need(isinstance(c["field_mm"], (int, float)) and c["field_mm"] > 0, "camera", "field_mm",
         "must be > 0")
    need(isinstance(c["exposure"], (int, float)) and c["exposure"] > 0, "camera", "exposure",
         "must be > 0")
    for k in ("full_well", "read_noise"):
        need(isinstance(c[k], (int, float)) and c[k] >= 0, "camera", k, "must be >= 0")
    need(is_int(c["bit_depth"]) and 0 <= c["bit_depth"] <= 32, "camera", "bit_depth",
         "must be an integer in [0, 32]")
    need(isinstance(c["hdr_exposures"], list) and all(
        isinstance(e, (int, float)) and e > 0 for e in c["hdr_exposures"]), "camera",
        "hdr_exposures", "must be a list of positive numbers")
    need(isinstance(p["gamma"], (int, float)) and 0.1 <= p["gamma"] <= 10, "projector",
         "gamma", "must be in [0.1, 10]")
    need(is_int(p["bits"]) and 0 <= p["bits"] <= 16, "projector", "bits",
         "must be an integer in [0, 16]")
    need(is_int(r["spp"]) and r["spp"] >= 1, "render", "spp", "must be an integer >= 1")
    need(is_int(r["emitter_samples"]) and r["emitter_samples"] >= 1, "render",
         "emitter_samples", "must be an integer >= 1")
    need(is_int(r["max_depth"]) and r["max_depth"] >= 2, "render", "max_depth",
         "must be an integer >= 2")
    need(is_int(r["envmap_width"]) and r["envmap_width"] >= 8 and r["envmap_width"] % 2 == 0,
         "render", "envmap_width", "must be an even integer >= 8")
    b = cfg["basis"]
    need(is_int(b["m"]) and b["m"] >= 1, "basis", "m", "must be an integer >= 1")
    need(isinstance(b["delta_deg"], (int, float)) and 0 < b["delta_deg"] < 180, "basis",
         "delta_deg", "must be in (0, 180)")
