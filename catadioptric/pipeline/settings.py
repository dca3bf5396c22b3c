"""Scene files (TOML): the one place for the defaults, and validation at the boundary.

A scene file has optional sections; every key is optional and unknown keys are errors:

- ``[device]`` (the paraboloid, :class:`catadioptric.simulator.optics.geometry.DeviceGeometry`),
  ``[optics]`` (device rung, :class:`catadioptric.simulator.optics.device.DeviceOptics`),
  ``[basis]`` (:class:`BasisSettings`: m caps of δ), ``[camera]`` (:class:`CameraSettings`),
  ``[projector]`` (:class:`catadioptric.simulator.capture.camera.ProjectorModel`), ``[render]``
  (:class:`RenderSettings`) — each section is that typed, validated dataclass, and its
  keys are the dataclass's fields;
- the object, one of: ``[pcb]`` (the built-in synthetic board, :class:`catadioptric.scenes.pcb.PCBParams`,
  every seed settable), ``[gerber]`` (a board from Gerber layers, :mod:`catadioptric.scenes.gerber`), or
  any number of ``[[object]]`` entries (meshes with materials and labels,
  :mod:`catadioptric.scenes.objects`). None of them: the built-in PCB;
- ``description``: free text (what the scene is for).

A loaded file is a :class:`SceneConfig` (one dataclass per section, the object, where every
value came from); commands change it only through :meth:`SceneConfig.replace`, which
validates again. The defaults are the dataclasses' own (the simulator's, where it has the
type); :data:`DEFAULTS` spells them out as plain values. Paths in the file are relative to
it.
"""
from __future__ import annotations

import functools

import copy
import dataclasses
import os

import tomllib

from catadioptric.simulator import checks as ck
from catadioptric.simulator.capture.camera import CameraModel, ProjectorModel
from catadioptric.simulator.optics.device import DeviceOptics
from catadioptric.simulator.errors import InputError
from catadioptric.simulator.optics.geometry import DeviceGeometry
from catadioptric.simulator.optics.patterns import DEFAULT_DELTA_DEG, DEFAULT_M, BasisPatterns

_CAMERA = CameraModel()

RUNGS = ("distant", "local", "collimated", "device")
OBJECT_SECTIONS = ("pcb", "gerber", "object")
#: The largest image and basis the CLI renders without ``--force`` (see :func:`estimate`).
LIMITS = {"resolution": 2048, "m": 2000, "seconds": 3600.0, "memory_gb": 8.0}


class ConfigError(InputError):
    """A scene configuration is missing, unparsable, or has unknown or bad values."""


# the value checks are the simulator's own (simulator/checks.py): one set for every file
def _events_or_auto(v):
    """``mirror_scatters``: an integer in [1, 8] or "auto" (the transport ladder picks)."""
    return None if v == "auto" or (ck.is_int(v) and 1 <= v <= 8) else \
        'an integer in [1, 8] or "auto"'


SCHEMA = {
    "device": {"focal_length_mm": ck.num(0, 1e4, open_lo=True),
               "hole_radius_mm": ck.num(0, 1e4),
               "rim_radius_mm": ck.num(0, 1e4, open_lo=True, optional=True),
               "true_focal_length_mm": ck.num(0, 1e4, open_lo=True, optional=True)},
    "basis": {"m": ck.int_in(1, 100000),
              "delta_deg": ck.num(0, 180, open_lo=True, open_hi=True)},
    "camera": {"resolution": ck.int_in(4, 8192), "field_mm": ck.num(0, 1e3, open_lo=True),
               "exposure": ck.num(0, 1e12, open_lo=True), "full_well": ck.num(0, 1e12),
               "read_noise_e": ck.num(0, 1e6), "bit_depth": ck.int_in(0, 32),
               "hdr_exposures": ck.num_list(0, 1e6, open_lo=True),
               "frames": ck.int_in(1, 10_000)},
    "projector": {"gamma": ck.num(0.1, 10), "bits": ck.int_in(0, 16),
                  "true_gamma": ck.num(0.1, 10, optional=True)},
    "render": {"rung": ck.one_of(*RUNGS, "auto"), "rung_error": ck.num(0, 10, open_lo=True),
               "spp": ck.int_in(1, 1 << 20),
               "emitter_samples": ck.int_in(1, 4096), "max_depth": ck.int_in(2, 64),
               "envmap_width": ck.int_in(8, 1 << 15), "series_spp": ck.int_in(2, 1 << 20),
               "optical_spp": ck.int_in(2, 1 << 20),
               "optical_emitter_samples": ck.int_in(1, 4096),
               "label_supersample": ck.int_in(1, 16), "mirror_scatters": _events_or_auto,
               "object_interreflection": ck.boolean(), "walk_filter_px": ck.int_in(0, 16)},
}


def _checked(obj, section: str) -> None:
    """Apply :data:`SCHEMA` ``[section]`` to a section dataclass (the message names the key;
    the loader puts the file and section before it)."""
    ck.check_fields(dataclasses.asdict(obj), SCHEMA[section], "")


@dataclasses.dataclass(frozen=True)
class BasisSettings:
    """``[basis]``: m caps of angular radius δ over the device's band (the basis of point-like
    patterns the series is rendered under, :meth:`BasisPatterns.regular`).

    m: number of caps; delta_deg: cap radius δ [deg]."""

    m: int = DEFAULT_M
    delta_deg: float = DEFAULT_DELTA_DEG

    def __post_init__(self):
        _checked(self, "basis")

    def patterns(self, geometry: DeviceGeometry) -> BasisPatterns:
        return BasisPatterns.regular(geometry, m=self.m, delta_deg=self.delta_deg)


@dataclasses.dataclass(frozen=True)
class CameraSettings:
    """``[camera]``: the image (resolution [px], square field [mm] around F) and the sensor
    (:class:`catadioptric.simulator.capture.camera.CameraModel`: exposure, full well [e⁻ at
    signal 1], read noise ``read_noise_e`` [e⁻ RMS per frame], ADC bits, frames per capture,
    HDR exposures; zeros = an ideal camera)."""

    resolution: int = 96
    field_mm: float = 18.0
    # the sensor's keys and defaults are CameraModel's own
    exposure: float = _CAMERA.exposure
    full_well: float = _CAMERA.full_well
    read_noise_e: float = _CAMERA.read_noise_e
    bit_depth: int = _CAMERA.bit_depth
    hdr_exposures: tuple = _CAMERA.hdr_exposures
    frames: int = _CAMERA.frames

    def __post_init__(self):
        _checked(self, "camera")
        object.__setattr__(self, "hdr_exposures", tuple(self.hdr_exposures))

    def model(self) -> CameraModel:
        """The sensor: a :class:`~catadioptric.simulator.capture.camera.CameraModel`."""
        return CameraModel(**{f.name: getattr(self, f.name)
                              for f in dataclasses.fields(CameraModel)})


@dataclasses.dataclass(frozen=True)
class RenderSettings:
    """``[render]``: the rung and every sample count the commands render with.

    ===========================  ==========================================================
    rung                         distant, local, collimated or device (the scene ladder), or
                                 auto (the default): the distant rung where the shipped rung
                                 error table (stability map c) puts its error for the
                                 object's radius within ``rung_error``, else the device
                                 (:func:`catadioptric.pipeline.rung.resolve_rung`)
    rung_error                   ``auto``: the largest relative RMS error of the distant
                                 series against the device's accepted (0.05)
    spp, emitter_samples         per-pattern renders (``render``, the demo's uniform image):
                                 camera samples per pixel, light samples per camera sample
    max_depth                    path depth of the object's own light (2 = direct)
    envmap_width                 width of the distant rung's environment map [px], even
    series_spp                   the one-pass basis series of demo, report and stability
                                 (two seeds of half each)
    optical_spp,                 the broad ± patterns of demo and stability (two seeds of
    optical_emitter_samples      optical_spp/2 each: few light samples over many camera
                                 samples, see :class:`catadioptric.pipeline.series.DemoSettings`)
    label_supersample            camera rays per pixel side for the ground-truth labels
    mirror_scatters              scattering events the device rung's camera-side renders
                                 follow (the light tracer and the ``device_field`` plugin's
                                 own default follow ``[optics] mirror_bounces``, 3). 4, with
                                 the walk through the objects: within max(2 %, 3 SE) of the
                                 event-converged reference on every cap of the default board
                                 and ``two_paints`` but one or two that noise explains; the
                                 brushed part's scene file asks for 5
                                 (docs/device-rung.md, "How many events"). "auto": the
                                 fewest the transport ladder found enough for the scene
                                 and size (:mod:`catadioptric.pipeline.transport`)
    object_interreflection       device rung, camera side: the walk through the objects too
                                 (the object's own light: object → object, object → mirror
                                 → object; the default). false: the walk on the mirror, the
                                 object's light direct (the old default: it misses up to
                                 13 % of a silver cap)
    walk_filter_px               device rung, one-pass series: the walk's pass (the light
                                 after the first scattering) filtered within each class
                                 over (2r + 1)² pixels
                                 (:mod:`catadioptric.simulator.rendering.walk_filter`):
                                 biased per pixel, each cap's class mean kept within
                                 0.7 %; most of the full transport's noise gone (2, the
                                 default; 0: off)
    ===========================  ==========================================================
    """

    rung: str = "auto"
    rung_error: float = 0.05
    spp: int = 64
    emitter_samples: int = 16
    max_depth: int = 2
    envmap_width: int = 512
    series_spp: int = 1024
    optical_spp: int = 256
    optical_emitter_samples: int = 8
    label_supersample: int = 4
    mirror_scatters: int = 4
    object_interreflection: bool = True
    walk_filter_px: int = 2

    def __post_init__(self):
        _checked(self, "render")
        if self.envmap_width % 2:
            raise InputError(f"envmap_width = {self.envmap_width!r}: must be even")


#: Section name → its type. ``[device]`` is the simulator's DeviceGeometry, ``[optics]``
#: its DeviceOptics and ``[projector]`` its ProjectorModel: the file's keys are their fields.
SECTIONS = {"device": DeviceGeometry, "optics": DeviceOptics, "basis": BasisSettings,
            "camera": CameraSettings, "projector": ProjectorModel, "render": RenderSettings}


#: Keys that were renamed because their unit changed: refused with the new name, never read
#: in the old unit. (section, old key) → what to write instead.
RENAMED = {("camera", "read_noise"): (
    "read_noise was in units of signal 1 and is no longer read: give read_noise_e, the read "
    "noise in e⁻ RMS per frame (the old value × full_well)")}


def _renamed(section: str, values, where: str) -> None:
    for key in values:
        if (section, key) in RENAMED:
            raise ConfigError(f"{where}: [{section}] {RENAMED[section, key]}")


def _section(section: str, values: dict, where: str):
    """One section's dataclass from plain values, or one line naming file, section, key."""
    cls = SECTIONS[section]
    _renamed(section, values, where)
    try:
        unknown = set(values) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise InputError(f"unknown key '{sorted(unknown)[0]}'; expected one of "
                             f"{sorted(f.name for f in dataclasses.fields(cls))}")
        if section in ("device", "projector"):  # the simulator's types: check the types first
            ck.check_fields(values, SCHEMA[section], "")
        return cls(**values)
    except (InputError, ValueError, TypeError) as e:
        raise ConfigError(f"{where}: [{section}] {e}") from None


@dataclasses.dataclass(frozen=True)
class SceneConfig:
    """A validated scene configuration: one typed dataclass per section of a scene file, the
    object, and where each value came from. Built by :func:`load_scene_config`; changed only
    through :meth:`replace` and :meth:`replace_object` (each returns a new, validated one),
    so every command reads the same settings the same way.

    ``object``: the normalised object spec ``{"kind": "pcb"|"gerber"|"meshes", ...}``
    (:func:`catadioptric.scenes.normalise_object`). ``values``: per section, the plain
    values given (by the file, then flags or sweep points) — a section is its dataclass's
    defaults under them, so a default that follows another key (the rim 2f, say) keeps
    following it. ``file_keys`` / ``set_keys``: the keys the file set / set later."""

    device: DeviceGeometry = DeviceGeometry()
    optics: DeviceOptics = DeviceOptics()
    basis: BasisSettings = BasisSettings()
    camera: CameraSettings = CameraSettings()
    projector: ProjectorModel = ProjectorModel()
    render: RenderSettings = RenderSettings()
    object: dict = dataclasses.field(default_factory=lambda: {"kind": "pcb", "params": {}})
    description: str = ""
    scene_file: str | None = None
    values: dict = dataclasses.field(default_factory=dict)
    file_keys: dict = dataclasses.field(default_factory=dict)
    set_keys: dict = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        try:
            self.optics.check(self.device)
        except (ValueError, TypeError) as e:
            raise ConfigError(f"[optics] {e}") from None

    def section(self, name: str, *, where: str = "command line", **values):
        """``[name]``'s dataclass with ``values`` over the values given so far (validated;
        this configuration is not changed)."""
        return _section(name, {**self.values.get(name, {}), **values}, where)

    def replace(self, *, where: str = "command line", **sections) -> "SceneConfig":
        """A copy with new values: ``sections`` maps a section name to plain values for its
        keys (None leaves a key), e.g. ``cfg.replace(render={"spp": 8})``; all sections are
        changed together, then validated (errors name ``where``, the section and the key).
        The keys set are recorded (:meth:`source` says ``"flag"``)."""
        unknown = set(sections) - set(SECTIONS)
        if unknown:
            raise TypeError(f"replace(): unknown section(s) {sorted(unknown)}")
        new, given, keys = {}, dict(self.values), dict(self.set_keys)
        for name, values in sections.items():
            values = {k: v for k, v in values.items() if v is not None}
            if not values:
                continue
            new[name] = self.section(name, where=where, **values)
            given[name] = {**given.get(name, {}), **values}
            keys[name] = tuple(sorted(set(keys.get(name, ())) | set(values)))
        if not new:
            return self
        try:
            return dataclasses.replace(self, **new, values=given, set_keys=keys)
        except ConfigError as e:
            raise ConfigError(f"{where}: {e}") from None

    def replace_object(self, *, where: str = "sweep point", **params) -> "SceneConfig":
        """A copy whose built-in PCB has ``params`` (:class:`catadioptric.scenes.pcb.PCBParams`
        fields), validated."""
        from catadioptric.scenes import normalise_object
        if self.object["kind"] != "pcb":
            raise ConfigError(f"{where}: {sorted(params)}: the scene's object is not the "
                              "built-in PCB")
        try:
            obj = normalise_object("pcb", {**self.object["params"], **params}, base="")
        except (ValueError, TypeError) as e:
            raise ConfigError(f"{where}: {e}") from None
        return dataclasses.replace(self, object=obj)

    def given(self, section: str) -> set:
        """The keys of ``[section]`` set by the scene file or later (not defaults)."""
        return set(self.values.get(section, ()))

    def source(self, section: str, key: str) -> str:
        """Where a setting's value came from: ``"flag"`` (set after loading), ``"scene
        file"`` or ``"default"``."""
        if key in self.set_keys.get(section, ()):
            return "flag"
        return "scene file" if key in self.file_keys.get(section, ()) else "default"

    def to_dict(self) -> dict:
        """Plain values (JSON): every section in full, the object, the description, the
        scene file and which keys it set — what output metadata records."""
        d = {s: dataclasses.asdict(getattr(self, s)) for s in SECTIONS}
        d["camera"]["hdr_exposures"] = list(self.camera.hdr_exposures)
        return {**d, "object": copy.deepcopy(self.object), "description": self.description,
                "scene_file": self.scene_file, "given": copy.deepcopy(self.values),
                "scene_file_keys": {k: list(v) for k, v in self.file_keys.items()},
                "set_keys": {k: list(v) for k, v in self.set_keys.items()}}

    @classmethod
    def from_dict(cls, d: dict, where: str = "recorded scene") -> "SceneConfig":
        """The configuration :meth:`to_dict` recorded (e.g. in a demo's summary), validated
        again."""
        try:
            given = _recorded(d.get("given") or {s: d[s] for s in SECTIONS}, where)
            return cls(**{s: _section(s, given.get(s, {}), where) for s in SECTIONS},
                       object=d["object"], description=d.get("description", ""),
                       scene_file=d.get("scene_file"), values=given,
                       file_keys={k: tuple(v) for k, v in d.get("scene_file_keys", {}).items()},
                       set_keys={k: tuple(v) for k, v in d.get("set_keys", {}).items()})
        except (KeyError, TypeError, AttributeError):
            raise ConfigError(f"{where}: not a scene configuration") from None


def _recorded(given: dict, where: str) -> dict:
    """A configuration recorded by an earlier version, in today's keys: ``[camera]
    read_noise`` (units of signal 1) becomes ``read_noise_e`` = read_noise × full_well (what
    it meant); a file's keys are refused instead (:data:`RENAMED`)."""
    cam = dict(given.get("camera") or {})
    if "read_noise" not in cam:
        return given
    old = float(cam.pop("read_noise"))
    if old > 0 and not float(cam.get("full_well", 0.0)) > 0:
        raise ConfigError(f"{where}: [camera] read_noise = {old:g} without a full well: not "
                          "expressible in e⁻")
    cam["read_noise_e"] = old * float(cam.get("full_well", 0.0))
    return {**given, "camera": cam}


def _default(field):
    v = field.default
    return list(v) if isinstance(v, tuple) else v


#: Every key of a scene file's sections with its default, as plain values (None: follows
#: another key, e.g. the rim 2f); what ``scenes/pcb.toml`` spells out (tests/test_settings.py
#: keeps the two equal).
DEFAULTS = {s: {f.name: _default(f) for f in dataclasses.fields(cls)}
            for s, cls in SECTIONS.items()}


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


def load_scene_config(path: str | None = None) -> SceneConfig:
    """The validated configuration of the scene file ``path`` (None: the defaults and the
    built-in PCB): each section's keys over its dataclass's defaults."""
    from catadioptric.scenes import normalise_object

    user = {} if path is None else _read_toml(path)
    where = path or "defaults"
    base = os.path.dirname(os.path.abspath(path)) if path else os.getcwd()
    objects = {k: user.pop(k) for k in OBJECT_SECTIONS if k in user}
    if len(objects) > 1:
        raise ConfigError(f"{where}: give one object: [pcb], [gerber] or [[object]] entries, "
                          f"not {sorted(objects)}")
    description = user.pop("description", "")
    if not isinstance(description, str):
        raise ConfigError(f"{where}: description must be a string")
    sections = {}
    for section, values in user.items():
        if section not in SECTIONS:
            raise ConfigError(f"{where}: unknown section [{section}]; expected one of "
                              f"{sorted(list(SECTIONS) + list(OBJECT_SECTIONS))}")
        if not isinstance(values, dict):
            raise ConfigError(f"{where}: [{section}] must be a table")
        _renamed(section, values, where)
        for key in values:
            if key not in DEFAULTS[section]:
                raise ConfigError(f"{where}: unknown key '{key}' in [{section}]; expected one "
                                  f"of {sorted(DEFAULTS[section])}")
        sections[section] = _section(section, values, where)
    kind, spec = next(iter(objects.items())) if objects else ("pcb", {})
    try:
        obj = normalise_object(kind, spec, base=base)
    except (ValueError, TypeError) as e:
        raise ConfigError(f"{where}: {e}") from None
    try:
        return SceneConfig(**sections, object=obj, description=description,
                           scene_file=os.path.abspath(path) if path else None,
                           values={s: dict(v) for s, v in user.items()},
                           file_keys={s: tuple(sorted(v)) for s, v in user.items()})
    except ConfigError as e:
        raise ConfigError(f"{where}: {e}") from None


@functools.lru_cache(maxsize=1)
def render_rates() -> dict:
    """The rate table the estimate reads (``catadioptric/pipeline/data/render_rates.json``,
    written by ``python -m benchmarks.render_rates --install``): per kind of render, the
    fixed cost t₀ [s] and the rate [pixel·sample·image per s], with the machine it was
    measured on and the held-out checks."""
    import importlib.resources
    import json
    with importlib.resources.files("catadioptric.pipeline").joinpath(
            "data/render_rates.json").open(encoding="utf-8") as f:
        return json.load(f)


def estimate(cfg: SceneConfig, *, images: int, spp: int, one_pass: bool,
             rung: str | None = None) -> dict:
    """Time [s] and memory [GB] of a ``render``, as a user runs it (a new process: imports,
    scene, kernels, the render): t = t₀ + work / rate with work = pixels · spp · images
    (· emitter samples per pattern), t₀ and the rate per kind of render — one pass or per
    pattern, on the device side (device, collimated; ``auto``, not yet resolved, is
    estimated as the device, the dearer rung) or the distant side (distant, local) — from
    :func:`render_rates`, measured on the shipped scenes on the machine the table names.
    ``rung``: the rung rendered (default: the scene's). Memory: the images, float32, plus a
    block of ≈ 1 GB."""
    n = cfg.camera.resolution ** 2
    device = (rung or cfg.render.rung) in ("device", "collimated", "auto")
    kind = ("one_pass_" if one_pass else "per_pattern_") + ("device" if device else "distant")
    k = render_rates()["rates"][kind]
    work = n * spp * images * (1 if one_pass else cfg.render.emitter_samples)
    seconds = k["t0_s"] + work / k["rate_per_s"]
    memory = 4.0 * n * images * 3 / 1e9 + 1.0
    return {"seconds": seconds, "memory_gb": memory}


__all__ = ["DEFAULTS", "SECTIONS", "ConfigError", "SceneConfig", "BasisSettings",
           "CameraSettings", "RenderSettings", "load_scene_config", "estimate", "render_rates",
           "LIMITS", "RUNGS"]
