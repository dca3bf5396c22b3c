"""The command line's scene: the scene file with the flags' plain-value overrides
(:func:`configure`; :func:`scene_config` is the commands' adapter of their parsed flags),
the camera model it names, and the size check of a request
(:func:`catadioptric.pipeline.settings.estimate`, refused above :data:`catadioptric.pipeline.settings.LIMITS` unless
``--force``). The rung ``auto`` is resolved by :mod:`catadioptric.pipeline.rung`."""
from __future__ import annotations

import math
import os
import sys

from catadioptric.simulator.errors import InputError

from catadioptric.pipeline.settings import (LIMITS, ConfigError, SceneConfig, estimate,
                                           load_scene_config, render_rates)
from catadioptric.pipeline.pattern_files import read_weights


#: The plain values that override a scene file's keys (the commands' flags of the same
#: names): name → (section, key).
SCENE_OVERRIDES = {
    "res": ("camera", "resolution"), "spp": ("render", "spp"),
    "delta": ("basis", "delta_deg"), "rung": ("render", "rung"),
    "rung_error": ("render", "rung_error"),
    "exposure": ("camera", "exposure"), "full_well": ("camera", "full_well"),
    "read_noise": ("camera", "read_noise_e"), "bit_depth": ("camera", "bit_depth"),
    "projector_gamma": ("projector", "gamma"), "projector_bits": ("projector", "bits"),
    "focal_length": ("device", "focal_length_mm"), "hole_radius": ("device", "hole_radius_mm"),
}


def configure(scene: str | None = None, *, patterns: str = "", hdr: str | None = None,
              **values) -> SceneConfig:
    """The scene file ``scene`` (None: the defaults) with plain-value overrides, validated.

    ``values``: names of :data:`SCENE_OVERRIDES` (None leaves the file's value); ``hdr``:
    comma-separated exposures; ``patterns``: ``basis:N`` sets m, a weights file from ``fit``
    sets the basis it was fitted on."""
    unknown = set(values) - set(SCENE_OVERRIDES)
    if unknown:
        raise TypeError(f"configure(): unknown override(s) {sorted(unknown)}")
    cfg = load_scene_config(scene)
    changes: dict = {}
    for name, (section, key) in SCENE_OVERRIDES.items():
        if values.get(name) is not None:
            changes.setdefault(section, {})[key] = values[name]
    if hdr:
        try:
            changes.setdefault("camera", {})["hdr_exposures"] = [float(x) for x in hdr.split(",")]
        except ValueError:
            raise ConfigError(f"--hdr: expected comma-separated exposures, got "
                              f"{hdr!r}") from None
    patterns = patterns or ""
    if patterns.endswith(".json") and os.path.isfile(patterns):
        # a weights file from `fit` carries its basis: render over that basis
        _, extra = read_weights(patterns)
        b = extra.get("basis")
        if isinstance(b, dict) and "theta_deg" in b:
            m, delta = len(b["theta_deg"]), float(b["delta_deg"])
            given = values.get("delta")
            if given is not None and not math.isclose(given, delta):
                raise ConfigError(f"--delta {given} differs from the δ = {delta:g}° of "
                                  f"the basis {patterns} was fitted on")
            changes["basis"] = {"m": m, "delta_deg": delta}
    if patterns.startswith("basis:"):
        try:
            changes.setdefault("basis", {})["m"] = int(patterns.split(":", 1)[1])
        except ValueError:
            raise ConfigError(f"--patterns {patterns}: expected basis:N with an integer "
                              "N") from None
    return cfg.replace(where="command line", **changes)


def scene_config(args) -> SceneConfig:
    """The command line's scene (the command layer's adapter of :func:`configure`: the
    parsed flags a command has)."""
    return configure(getattr(args, "scene", None), patterns=getattr(args, "patterns", ""),
                     hdr=getattr(args, "hdr", None),
                     **{k: getattr(args, k, None) for k in SCENE_OVERRIDES})


def check_request(cfg, *, images: int, spp: int, one_pass: bool, force: bool, quiet: bool,
                  rung: str | None = None):
    """Refuse a request far beyond the machine (unless ``force``); say what a long one
    will cost (``rung``: the rung rendered, default the scene's)."""
    res, m = cfg.camera.resolution, cfg.basis.m
    est = estimate(cfg, images=images, spp=spp, one_pass=one_pass, rung=rung)
    over = []
    if res > LIMITS["resolution"]:
        over.append(f"resolution {res} > {LIMITS['resolution']}")
    if m > LIMITS["m"]:
        over.append(f"m = {m} > {LIMITS['m']} basis patterns")
    if est["seconds"] > LIMITS["seconds"]:
        over.append(f"≈ {est['seconds'] / 3600:.1f} h > {LIMITS['seconds'] / 3600:g} h")
    if est["memory_gb"] > LIMITS["memory_gb"]:
        over.append(f"≈ {est['memory_gb']:.1f} GB > {LIMITS['memory_gb']:g} GB of memory")
    where = rates_machine()
    if over and not force:
        raise InputError("request too large (" + "; ".join(over) + f"; estimated "
                         f"{est['seconds'] / 60:.0f} min, {est['memory_gb']:.1f} GB on {where})"
                         "; reduce it, or pass --force")
    if not quiet and est["seconds"] > 30:
        print(f"estimate: ≈ {est['seconds'] / 60:.1f} min, {est['memory_gb']:.1f} GB "
              f"(on {where})", file=sys.stderr)
    return est


def rates_machine() -> str:
    """The machine the estimate's rates were measured on, in words."""
    m = render_rates()["machine"]
    isa = "AVX-512"  # machine record: the words of the table's machine, not a log
    return f"{m['cpu']}, {m['cores']} cores, {'with' if m['avx512'] else 'without'} {isa}"


__all__ = ["SCENE_OVERRIDES", "configure", "scene_config", "check_request"]
