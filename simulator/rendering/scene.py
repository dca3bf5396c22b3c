"""The scene: a thin wrapper over ``mi.Scene`` whose pattern is changed through ``mi.traverse``.

Rungs (design notes, "fidelity ladder"):

- :class:`DistantScene` — *distant*: the object lit by an environment map holding L(ω)
  (the paper's eq. 2), seen by an orthographic camera looking down the optical axis (−z), as
  the device's camera does through the mirror hole;
- :class:`DeviceScene` — *device*: projector (texture = the projector image of L through Φ,
  calibrated) + Fresnel lens (ideal or faceted) + rough paraboloid mirror with hole + pinhole
  camera above the hole, rendered by light tracing (``ptracer``); and *collimated*: the
  projector and lens replaced by a ``directionalarea`` emitter in the lens plane (what an
  ideal lens produces).

Lengths in [mm]; radiance in relative units [W/(sr·m²)] (a pattern value of 1 is the
projector's full, calibrated output: on every rung it arrives at F as radiance 1).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from ..errors import InputError
from ..optics.patterns import (
    ENVMAP_TO_WORLD,
    BasisPatterns,
    EnvmapRaster,
    Pattern,
    uniform_pattern,
)
from ..runtime import dr, mi


# ---------------------------------------------------------------------------------------
# What renderers need from a scene: one small typed object per kind of illumination
# ---------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class DistantLight:
    """The distant rung's illumination: radiance L(ω) from infinitely far on the band of
    ``basis``; the environment map (``emitter.data``) holds the current pattern."""

    basis: BasisPatterns
    #: the per-pattern projector model (gamma, quantisation) or None (ideal)
    projector: object = None


@dataclasses.dataclass(frozen=True)
class DeviceLight:
    """The device (or collimated) rung's illumination: a collimated beam from the lens plane
    ``lens_z_mm`` (projector + lens, or ``directionalarea``) scattered by the mirror shape
    with id ``mirror_id`` (the lens, where there is one, has id ``lens_id``), calibrated
    by ``calibration``."""

    basis: BasisPatterns
    geometry: object  # catadioptric.simulator.optics.geometry.DeviceGeometry
    optics: object  # catadioptric.simulator.optics.device.DeviceOptics
    calibration: object  # catadioptric.simulator.optics.calibration.Calibration
    lens: str  # "ideal", "faceted", or "none" (the collimated rung)
    direct_only: bool  # the object's own light is direct (max_depth 2)
    projector: object = None
    mirror_id: str = "mirror"
    lens_id: str = "lens"

    def camera_side_problem(self) -> str | None:
        """Why the camera-side transport (:mod:`catadioptric.simulator.rendering.integrators.device_field`) does
        not apply, or None where it does."""
        if self.lens == "faceted":
            return ("the camera-side device renderer assumes the ideal lens; the faceted lens "
                    "needs the light tracer")
        if not self.direct_only:
            return "the camera-side device renderer computes direct light (max_depth 2)"
        return None

    def integrator_props(self) -> dict:
        """Plugin parameters of ``device_field`` / ``device_pattern`` for this device. The
        calibration factor is what the projector emits for a cap's pixel of value c(θ):
        c itself, or through a projector model without quantisation (a γ mismatch),
        (c^(1/γ))^γ_true, exact for the basis caps of ``device_field``."""
        from .integrators.props import floats
        g, c = self.geometry, self.calibration
        factor = c.factor
        if self.projector is not None and not self.projector.bits:
            factor = self.projector.emitted(factor)
        return {"focal_length_mm": float(g.focal_length_mm),
                "mirror_focal_length_mm": float(g.built().focal_length_mm),
                "hole_radius_mm": float(g.hole_radius_mm),
                "rim_radius_mm": float(g.rim_radius_mm),
                "lens_z_mm": float(self.optics.lens_z_mm), "mirror": self.mirror_id,
                "lens": self.lens_id,
                "calibration_theta_deg": floats(np.degrees(c.theta)),
                "calibration_factor": floats(factor),
                "beam_irradiance": float(c.beam_irradiance),
                "mirror_scatters": int(self.optics.mirror_bounces)}


#: Pixel labels: a pixel whose subsamples see more than one class.
MIXED = -1
#: Pixel labels: a pixel that sees only unlabelled surfaces or nothing (not scored).
BACKGROUND = -2


class _SceneWrapper:
    """What every rung's wrapper shares: ``.scene`` (an ``mi.Scene``) with one sensor, and
    the pixel → object mapping taken from that sensor."""

    scene: mi.Scene
    resolution: int

    @property
    def sensor(self):
        return self.scene.sensors()[0]

    def set_pattern(self, pattern: Pattern) -> None:
        """Show ``pattern``: its emitter texture (the subclass's :meth:`texture`) written into
        the scene through ``mi.traverse``, no rebuild; a pattern dark everywhere is refused."""
        if not isinstance(pattern, Pattern):
            raise TypeError(f"expected a Pattern, got {type(pattern).__name__}")
        data = self.texture(pattern)
        if not np.any(data > 0):
            raise InputError(f"pattern {pattern.name!r} is zero everywhere: nothing to render")
        self.params[self._key] = mi.TensorXf(data)
        self.params.update()
        self.pattern = pattern

    def _subsample_rays(self, supersample: int):
        n, s = self.resolution, supersample
        if not (isinstance(s, int) and s >= 1):
            raise InputError(f"supersample must be an integer >= 1, got {s!r}")
        g = (np.arange(s) + 0.5) / s
        sub = np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)  # (s², [dy, dx])
        rows, cols = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
        px = (cols[..., None] + sub[None, None, :, 1]) / n
        py = (rows[..., None] + sub[None, None, :, 0]) / n
        pos = mi.Point2f(px.ravel().astype(np.float32), py.ravel().astype(np.float32))
        ray, _ = self.sensor.sample_ray(0.0, 0.5, pos, mi.Point2f(0.5, 0.5))
        return ray

    def pixel_points(self, supersample: int = 4) -> np.ndarray:
        """Where camera rays through an s×s grid in each pixel hit the plane z = 0 [mm]:
        (H, W, s², 2) board coordinates (x, y), from the Mitsuba sensor itself so that labels
        and images share one pixel mapping."""
        n, s = self.resolution, supersample
        ray = self._subsample_rays(s)
        o = np.array(ray.o)
        dvec = np.array(ray.d)
        t = -o[2] / dvec[2]
        xy = (o[:2] + t * dvec[:2]).T
        return xy.reshape(n, n, s * s, 2)

    def _first_hits(self, supersample: int):
        """The shape (pointer, int64) each camera subsample ray hits first, and whether it hits
        one: traced once per supersample (the shapes never change after construction, only
        the emitter's texture; :meth:`shape_hits` and :meth:`pixel_labels` share it)."""
        cache = self.__dict__.setdefault("_hits_cache", {})
        if supersample not in cache:
            si = self.scene.ray_intersect(self._subsample_rays(supersample))
            cache[supersample] = (
                np.array(dr.reinterpret_array(mi.UInt32, si.shape)).astype(np.int64),
                np.array(si.is_valid()))
        return cache[supersample]

    def shape_hits(self, shape_ids, supersample: int = 4) -> dict:
        """How many of the camera's rays (an s×s grid in each pixel) hit each of the shapes
        ``shape_ids`` first: ``{id: count}`` (0: the camera does not see it)."""
        ptrs = {}
        for shape in self.scene.shapes():
            if shape.id() in shape_ids:
                ptrs[int(dr.reinterpret_array(mi.UInt32, mi.ShapePtr(shape))[0])] = shape.id()
        hit, valid = self._first_hits(supersample)
        keys, counts = np.unique(hit[valid], return_counts=True)
        found = {ptrs[int(k)]: int(c) for k, c in zip(keys, counts) if int(k) in ptrs}
        return {i: found.get(i, 0) for i in shape_ids}

    def pixel_labels(self, shape_labels: dict, supersample: int = 4) -> np.ndarray:
        """Ground truth from what the camera sees: the class of the first surface that camera
        rays through an s×s grid in each pixel hit (the sensor's own rays).

        ``shape_labels`` maps shape ids to class indices ≥ 0; other shapes and misses are
        background. Returns (H, W) int8: the class where all subsamples agree,
        :data:`MIXED` where they see different classes (or a class and background),
        :data:`BACKGROUND` where they see no labelled surface."""
        n, s = self.resolution, supersample
        ids = {}
        for shape in self.scene.shapes():
            if shape.id() in shape_labels:
                key = int(dr.reinterpret_array(mi.UInt32, mi.ShapePtr(shape))[0])
                ids[key] = int(shape_labels[shape.id()])
        missing = set(shape_labels) - {sh.id() for sh in self.scene.shapes()}
        if missing:
            raise InputError(f"pixel_labels: no shapes with ids {sorted(missing)} in the scene")
        hit, valid = self._first_hits(s)
        lut_keys = np.array(sorted(ids), dtype=np.int64)
        lab = np.full(hit.shape, BACKGROUND, np.int64)
        if lut_keys.size:
            pos = np.clip(np.searchsorted(lut_keys, hit), 0, lut_keys.size - 1)
            known = valid & (lut_keys[pos] == hit)
            lab[known] = np.array([ids[k] for k in lut_keys])[pos[known]]
        lab = lab.reshape(n, n, s * s)
        pure = np.all(lab == lab[..., :1], axis=-1)
        return np.where(pure, lab[..., 0], MIXED).astype(np.int8)


def _check_common(resolution, field_mm, max_depth):
    if not (isinstance(resolution, int) and 4 <= resolution <= 8192):
        raise InputError(f"resolution must be an integer in [4, 8192] px, got {resolution!r}")
    if not (isinstance(field_mm, (int, float)) and field_mm > 0):
        raise InputError(f"field_mm must be a positive number [mm], got {field_mm!r}")
    if not (isinstance(max_depth, int) and max_depth >= 2):
        raise InputError(f"max_depth must be an integer >= 2, got {max_depth!r}")


class DistantScene(_SceneWrapper):
    """Object + envmap emitter + orthographic camera, one ``mi.Scene`` built once.

    Parameters
    ----------
    object_shapes:
        ``{name: mi.Shape or dict}`` of the object at F (e.g. :meth:`catadioptric.scenes.pcb.PCB.mitsuba_shapes`).
    basis:
        The basis patterns that :meth:`set_pattern` rasterises.
    resolution:
        Image size in pixels (square) [px].
    field_mm:
        Side of the square field of view on the object plane z = 0 [mm].
    envmap_width:
        Width of the lat-long envmap bitmap [texels]; height is width/2 + 1.
    max_depth:
        Path depth of the scene's own ``path`` integrator (2 = direct light only, 3 = one
        interreflection); :class:`catadioptric.simulator.rendering.render.Renderer` may use another integrator.
    sampler:
        Mitsuba sampler; ``multijitter`` (stratified) gave 3–5× less noise than
        ``independent`` at equal spp on the PCB under cap patterns.
    """

    rung = "distant"

    def __init__(self, object_shapes: dict, basis: BasisPatterns, *, resolution: int = 128,
                 field_mm: float = 18.0, envmap_width: int = 512, max_depth: int = 3,
                 sampler: str = "multijitter", projector=None):
        _check_common(resolution, field_mm, max_depth)
        self.basis = basis
        self.resolution = resolution
        self.field_mm = float(field_mm)
        self.max_depth = max_depth
        self.sampler = sampler
        self.projector = projector  # catadioptric.simulator.capture.camera.ProjectorModel or None (ideal)
        self.raster = EnvmapRaster(basis, width=envmap_width)
        half = 0.5 * self.field_mm
        to_world = (mi.ScalarTransform4f().look_at(origin=[0, 0, 100.0], target=[0, 0, 0],
                                                   up=[0, 1, 0])
                    @ mi.ScalarTransform4f().scale([half, half, 1.0]))
        d = {
            "type": "scene",
            "integrator": {"type": "path", "max_depth": max_depth, "hide_emitters": True},
            "sensor": {
                "type": "orthographic", "to_world": to_world,
                "sampler": {"type": sampler},
                "film": {"type": "hdrfilm", "width": resolution, "height": resolution,
                         "pixel_format": "luminance", "rfilter": {"type": "box"}},
            },
            "emitter": {"type": "envmap", "to_world": mi.ScalarTransform4f(ENVMAP_TO_WORLD),
                        "bitmap": mi.Bitmap(self._envmap_data(uniform_pattern())[:, 1:-1])},
        }
        self._base = dict(d)
        d.update(object_shapes)
        self.scene: mi.Scene = mi.load_dict(d)
        self.params = mi.traverse(self.scene)
        self._key = "emitter.data"
        self.pattern: Pattern | None = uniform_pattern()

    @property
    def light(self) -> DistantLight:
        """What renderers need (:class:`DistantLight`)."""
        return DistantLight(self.basis, self.projector)

    def _envmap_data(self, pattern: Pattern) -> np.ndarray:
        """The envmap tensor Mitsuba 3.9 keeps: H × (W + 2) × 3, periodic columns padded."""
        img = self.raster.image(pattern)
        if self.projector is not None:
            img = self.projector.emitted(img)
        padded = np.concatenate([img[:, -1:], img, img[:, :1]], axis=1)
        return np.ascontiguousarray(np.repeat(padded[..., None], 3, axis=2), dtype=np.float32)

    def texture(self, pattern: Pattern) -> np.ndarray:
        """The envmap of ``pattern`` as :meth:`set_pattern` writes it [W/(sr·m²)]."""
        return self._envmap_data(pattern)

    def export_dict(self, shapes: dict) -> dict:
        """The scene as a plain dictionary (for :func:`catadioptric.simulator.files.export.write_scene_xml`):
        camera, integrator and the envmap of the current pattern, plus ``shapes`` (which must
        be file-based, e.g. ``ply``)."""
        d = dict(self._base)
        em = dict(d["emitter"])
        em["bitmap"] = mi.Bitmap(self._envmap_data(self.pattern)[:, 1:-1])
        em["to_world"] = ENVMAP_TO_WORLD
        d["emitter"] = em
        d.update(shapes)
        return d

    def describe(self) -> dict:
        return {"rung": self.rung, "resolution": self.resolution, "field_mm": self.field_mm,
                "envmap_shape": list(self.raster.shape), "max_depth": self.max_depth,
                "integrator": "path", "camera": "orthographic, looking down -z, box filter"}


class DeviceScene(_SceneWrapper):
    """The device (or collimated) rung as one ``mi.Scene``: projector, lens, mirror, camera.

    Parameters
    ----------
    object_shapes:
        ``{name: mi.Shape or dict}`` of the object at F.
    basis:
        The basis patterns that :meth:`set_pattern` rasterises into the projector image.
    geometry, optics:
        :class:`catadioptric.simulator.optics.geometry.DeviceGeometry` (Φ, hole, rim) and
        :class:`catadioptric.simulator.optics.device.DeviceOptics` (lens, mirror roughness, projector, camera).
    rung:
        ``"device"``: ``projector`` emitter at the lens's focal point + lens (ideal thin lens
        or faceted PMMA mesh); ``"collimated"``: a ``directionalarea`` emitter in the lens
        plane emitting along +z with the projector image as its texture (what the ideal lens
        produces: the two agree in expectation; the projector importance-samples its bright
        pixels, ``directionalarea`` samples its area uniformly).
    calibration:
        :class:`catadioptric.simulator.optics.calibration.Calibration`; default: derived from the mirror BSDF.
        The projector image of a pattern is ``L(Φ⁻¹(p))·c(θ(p))`` with the beam irradiance
        E⊥ = 1/K(θ_min), so that L arrives at F.
    resolution, field_mm:
        Image size [px] (square) and side of the field on the object plane z = 0 [mm]; the
        pinhole camera sits ``optics.camera_distance_mm`` above F.
    max_depth:
        2 = direct light on the object, 3 = one interreflection on the object, as for
        :class:`DistantScene`. The light tracer follows up to ``optics.mirror_bounces`` mirror
        scatters on top (the rough concave mirror re-scatters its own light: +3.3 % on the
        outer ring at α = 0.2).
    projector:
        :class:`catadioptric.simulator.capture.camera.ProjectorModel` (gamma, quantisation) or ``None`` (ideal).
    sampler:
        Mitsuba sampler of the sensor. ``multijitter`` (stratified; the default, as for
        :class:`DistantScene`): the camera-side integrators stratify every dimension of a
        pixel's samples — the footprint, the cap samples, the walk — over its spp samples;
        on the default board at 48² (6 caps, 2 scattering events) that is 2.6× (substrate),
        5× (silver) and 11× (gold) less variance per camera sample than ``independent``
        (``benchmarks/variance.py``). The light tracer is unbiased with either.

    Rendered with ``ptracer`` (light tracing): ``projector`` is a delta-position light that
    camera paths never hit, and ``directionalarea`` renders correctly only with a particle
    tracer. :mod:`catadioptric.simulator.rendering.integrators.device_field` renders the same scene from the camera side.
    """

    def __init__(self, object_shapes: dict, basis: BasisPatterns, *, geometry, optics=None,
                 rung: str = "device", calibration=None, resolution: int = 64,
                 field_mm: float = 18.0, max_depth: int = 2, projector=None,
                 sampler: str = "multijitter"):
        import dataclasses
        import math

        from ..optics import lens as lens_plugin
        from ..optics.calibration import Calibration
        from ..optics.device import DeviceOptics, mirror_shape
        from ..optics.patterns import ProjectorRaster

        _check_common(resolution, field_mm, max_depth)
        if rung not in ("device", "collimated"):
            raise InputError(f"rung must be 'device' or 'collimated', got {rung!r}")
        optics = DeviceOptics() if optics is None else optics
        optics.check(geometry)
        self.rung = rung
        self.basis = basis
        self.geometry = geometry
        self.optics = optics
        self.resolution = resolution
        self.field_mm = float(field_mm)
        self.max_depth = max_depth
        self.projector = projector
        if calibration is None:
            # the collimated rung has no lens: its beam needs no lens-transmission term
            calibration = Calibration.derive(
                geometry, optics if rung == "device" else dataclasses.replace(optics,
                                                                              lens="ideal"))
        self.calibration = calibration
        self.raster = ProjectorRaster(basis, geometry, resolution=optics.projector_resolution)
        self.calibration_map = self.calibration.projector_map(self.raster)
        n = optics.projector_resolution
        fl, zl = optics.lens_focal_length_mm, optics.lens_z_mm
        rim = geometry.rim_radius_mm
        d_cam = optics.camera_distance_mm
        # ptracer depth: lens interfaces + mirror scatters + the object (+ its interreflection)
        depth = {"device": 4 if optics.lens == "ideal" else 5, "collimated": 3}[rung]
        depth += (optics.mirror_bounces - 1) + (max_depth - 2)
        self.light_path_depth = depth  # ptracer's max_depth
        tex = {"type": "bitmap", "bitmap": mi.Bitmap(np.zeros((n, n, 1), np.float32)),
               "raw": True, "filter_type": "nearest", "wrap_mode": "clamp"}
        e = self.calibration.beam_irradiance
        d = {
            "type": "scene",
            "integrator": {"type": "ptracer", "max_depth": depth, "hide_emitters": True},
            "sensor": {
                "type": "perspective", "fov_axis": "x",
                "fov": math.degrees(2 * math.atan(0.5 * self.field_mm / d_cam)),
                "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, d_cam],
                                                           target=[0, 0, 0], up=[0, 1, 0]),
                "near_clip": 1.0, "far_clip": 10.0 * d_cam,
                "sampler": {"type": sampler},
                "film": {"type": "hdrfilm", "width": resolution, "height": resolution,
                         "pixel_format": "luminance", "rfilter": {"type": "box"}},
            },
        }
        # the mirror as built (true_focal_length_mm, true_mirror_alpha where given); the
        # raster and the calibration above are those the projector's software assumes
        self.mirror = mirror_shape(geometry.built(), rings=optics.mirror_rings,
                                   segments=optics.mirror_segments,
                                   bsdf=optics.mirror_bsdf(built=True))
        d["mirror"] = self.mirror
        if rung == "device":
            if optics.lens == "ideal":
                lens_plugin.register()
                d["lens"] = {"type": "disk",
                             "to_world": mi.ScalarTransform4f().translate([0, 0, zl])
                             @ mi.ScalarTransform4f().scale(optics.lens_radius_mm),
                             "bsdf": {"type": lens_plugin.PLUGIN, "focal_length": fl}}
            else:
                from ..optics.fresnel_lens import fresnel_lens_mesh, lens_shape
                d["lens"] = lens_shape(fresnel_lens_mesh(
                    focal_length_mm=fl, radius_mm=optics.lens_radius_mm,
                    pitch_mm=optics.lens_pitch_mm, z_mm=zl))
            # the irradiance on the projector's virtual image plane at z = 1 is π·T·scale,
            # so the beam after the lens has E⊥ = π·T·scale/f_L²; up = −y puts image rows
            # along +y and columns along +x in the lens plane, as ProjectorRaster lays them
            d["projector"] = {
                "type": "projector", "irradiance": tex, "scale": e * fl * fl / math.pi,
                "fov": optics.projector_fov_deg(geometry), "fov_axis": "x",
                "to_world": mi.ScalarTransform4f().look_at(
                    origin=[0, 0, optics.projector_z_mm()], target=[0, 0, 0], up=[0, -1, 0])}
            self._key = "projector.irradiance.data"
        else:
            # a rectangle's texture runs columns along +x and rows along +y (as the raster);
            # directionalarea emits along the normal (+z) with E⊥ = the texture value
            tex_e = dict(tex)
            d["beam"] = {"type": "rectangle",
                         "to_world": mi.ScalarTransform4f().translate([0, 0, zl])
                         @ mi.ScalarTransform4f().scale([rim, rim, 1.0]),
                         "emitter": {"type": "directionalarea", "radiance": tex_e},
                         "bsdf": {"type": "null"}}
            self._key = "beam.emitter.radiance.data"
            self._beam_scale = e
        d.update(object_shapes)
        self.scene: mi.Scene = mi.load_dict(d)
        self.params = mi.traverse(self.scene)
        if self._key not in self.params:
            raise RuntimeError(f"Mitsuba scene has no parameter {self._key!r}; "
                               f"keys: {list(self.params.keys())[:20]}")
        self.pattern: Pattern | None = None
        self.set_pattern(uniform_pattern())

    @property
    def light(self) -> DeviceLight:
        """What renderers need (:class:`DeviceLight`)."""
        return DeviceLight(self.basis, self.geometry, self.optics, self.calibration,
                           lens=self.optics.lens if self.rung == "device" else "none",
                           direct_only=self.max_depth == 2, projector=self.projector)

    def projector_image(self, pattern: Pattern) -> np.ndarray:
        """What the projector shows for ``pattern``: (N, N) float32 in [0, 1], the raster of
        L through Φ times the calibration c(θ), then the projector model (if any)."""
        img = self.raster.image(pattern) * self.calibration_map
        if self.projector is not None:
            img = self.projector.emitted(img)
        return np.asarray(img, dtype=np.float32)

    def texture(self, pattern: Pattern) -> np.ndarray:
        """The emitter texture of ``pattern`` as :meth:`set_pattern` writes it: the projector
        image, on the collimated rung scaled to the beam's radiance."""
        img = self.projector_image(pattern)
        if self.rung == "collimated":
            img = img * np.float32(self._beam_scale)
        return np.ascontiguousarray(img[..., None])

    def describe(self) -> dict:
        return {"rung": self.rung, "resolution": self.resolution, "field_mm": self.field_mm,
                "max_depth": self.max_depth, "integrator": "ptracer",
                "device": self.geometry.to_dict(), "optics": self.optics.to_dict(),
                "calibration": {"beam_irradiance": self.calibration.beam_irradiance,
                                "rim_factor": float(self.calibration.factor[-1])},
                "camera": (f"perspective pinhole at z = {self.optics.camera_distance_mm:g} mm "
                           "looking down -z, box filter")}
