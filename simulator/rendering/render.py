"""Rendering: images of a scene under patterns, and illumination series (eq. 9).

Two front-ends over the integrator layer (:mod:`catadioptric.simulator.rendering.integrators`), each choosing from
the scene's typed :attr:`light` (:class:`catadioptric.simulator.rendering.scene.DistantLight` or
:class:`catadioptric.simulator.rendering.scene.DeviceLight`) what renders it:

- :class:`Renderer` — one image per pattern, the pattern swapped through ``mi.traverse``:
  on the distant rung Mitsuba's ``direct`` (``emitter_samples`` light samples per camera
  sample) or ``path`` integrator inside the layer's ``deterministic`` wrapper; on the device
  rung the light tracer (``ptracer``: projector → lens → mirror → object → camera), or with
  ``method="camera_side"`` the layer's ``device_pattern`` integrator (same light transport,
  estimated from the camera);
- :class:`OnePassRenderer` — all m basis images in one pass: ``reflectance_field`` on the
  distant rung (``shadow_rays=False``: the local rung), ``device_field`` on the device rung.

Images are radiance at the camera [W/(sr·m²)], relative (a pattern value 1 is the
projector's full calibrated output): linear response, no noise, no tone mapping.

Determinism: every camera-side render is bitwise reproducible for a given seed (global
sample index streams, ordered pixel sums; :mod:`catadioptric.simulator.rendering.integrators.base`). A pattern's
seed is derived from ``(seed, pattern name)``, so a pattern rendered twice gives the same
image and different patterns get independent noise. The light tracer is the exception: it
splats into the film with atomic adds, so its last bits follow thread timing (two renders
agree within float accumulation error, ≈ 1e-7 relative).
"""
from __future__ import annotations

import dataclasses
import time
import zlib
from typing import Callable, Sequence

import numpy as np

from . import integrators  # noqa: F401  (registers the plugins)
from ..errors import InputError
from ..optics.patterns import Pattern
from ..runtime import dr, mi
from .scene import DeviceLight, DistantLight


#: The options of the walk through the objects that the renderers pass on to the device
#: integrators (:mod:`.integrators.device_field`).
WALK_OPTIONS = ("vertex_mis", "object_branch", "object_splits")


def _walk_options(options) -> dict:
    """``options`` checked: a dict of :data:`WALK_OPTIONS` (None: the integrators' own)."""
    options = dict(options or {})
    unknown = set(options) - set(WALK_OPTIONS)
    if unknown:
        raise InputError(f"unknown walk options {sorted(unknown)}; known: {list(WALK_OPTIONS)}")
    return options


def check_spp_seed(spp, seed) -> None:
    """Validate the sample count and seed that every renderer takes."""
    if not (isinstance(spp, int) and not isinstance(spp, bool) and spp >= 1):
        raise InputError(f"spp must be an integer >= 1, got {spp!r}")
    if not (isinstance(seed, int) and not isinstance(seed, bool) and seed >= 0):
        raise InputError(f"seed must be an integer >= 0, got {seed!r}")


def _check_positive_int(name, v):
    if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
        raise InputError(f"{name} must be an integer >= 1, got {v!r}")


def _check_nonnegative_int(name, v):
    if not (isinstance(v, (int, np.integer)) and not isinstance(v, bool) and 0 <= v <= 64):
        raise InputError(f"{name} must be an integer in [0, 64], got {v!r}")


def _walk_filter_setting(walk_filter, labels, *, has_walk: bool, resolution: int):
    """(radius [px], labels or None) of a renderer's ``walk_filter``, checked: it filters
    the walk's own pass, so the renderer must have one, and it needs the (H, W) labels."""
    _check_nonnegative_int("walk_filter", walk_filter)
    if walk_filter and not has_walk:
        raise InputError("walk_filter filters the walk's own pass: it needs the device rung "
                         "(the camera side) with mirror_scatters >= 2 and walk_rate > 1")
    if walk_filter and (labels is None or np.shape(labels) != (resolution,) * 2):
        raise InputError("walk_filter needs the pixels' labels, (H, W) of the image")
    return int(walk_filter), (None if labels is None else np.asarray(labels))


def pattern_seed(seed: int, name: str) -> int:
    """The 32-bit Mitsuba seed for one pattern of a render with ``seed``."""
    return (int(seed) * 0x9E3779B1 + zlib.crc32(name.encode())) % (2 ** 32)


def versions() -> dict:
    return {"variant": mi.variant(), "mitsuba": mi.__version__, "drjit": dr.__version__}


@dataclasses.dataclass
class RenderStats:
    images: int = 0
    seconds: float = 0.0


class Renderer:
    """Images of a scene wrapper under patterns, one render per pattern (module docstring).

    Parameters
    ----------
    scene:
        :class:`catadioptric.simulator.rendering.scene.DistantScene` or :class:`catadioptric.simulator.rendering.scene.DeviceScene`.
    spp:
        Camera samples per pixel (>= 1); for the light tracer, light paths per pixel.
    seed:
        Base seed (>= 0).
    emitter_samples:
        Light samples per camera sample. Distant rung: ``None`` renders with Mitsuba's
        ``path`` (``max_depth`` of the scene), an integer N with ``direct`` (N emitter
        samples and one BSDF sample, combined by MIS; ``path`` runs with evaluated loops under
        a stratified sampler, :mod:`catadioptric.simulator.rendering.integrators.deterministic`): light sampling
        dominates the noise
        under cap patterns, so N > 1 buys noise more cheaply than spp (≈ 2× at equal noise
        on the PCB). Interreflection on the PCB is ≤ 0.6 % of the substrate's radiance under
        uniform light (0.1 % on the metals), which direct-only rendering leaves out. Device
        rung, camera side: projector-plane samples per camera sample (default 1), drawn as
        that many camera samples of one point each (``device_pattern``'s ``samples``).
    method:
        Device rung only: ``"light_tracer"`` (default) or ``"camera_side"``.
    mirror_scatters:
        Device rung, camera side: scattering events followed (default:
        ``optics.mirror_bounces``, the light tracer's).
    object_interreflection:
        Device rung, camera side: the walk also through the object (default False: the
        object's light is direct, and silver's worst cap on the default board is 7–13 %
        low at 2 events; the commands render True with 4 events:
        :mod:`.integrators.device_field`).
    walk_rate:
        Device rung, camera side, more than one scattering event: as
        :class:`OnePassRenderer`'s — the light the walk's vertices bring (smooth, ≤ 1 % of a
        class's mean on the default board) is rendered in a pass of its own at
        spp / walk_rate camera samples (at least 1; seed :func:`pattern_seed` (seed,
        name + "/walk")), the object point's own connection at spp. Default 4; 1 renders
        both in one pass. Both are unbiased.
    walk_filter:
        r [px] (with the walk's own pass): its image filtered within each class of
        ``labels`` (H, W), as :class:`OnePassRenderer`'s (:func:`.walk_filter.filtered_walk`).
        The filter is linear and the same for every pattern, so a pattern's filtered image
        is the filtered series weighted by the pattern (eq. 9 holds for the estimator): the
        optical check compares like with like. 0 (default): off.
    """

    def __init__(self, scene, *, spp: int = 64, seed: int = 0, emitter_samples: int | None = None,
                 method: str | None = None, mirror_scatters: int | None = None,
                 object_interreflection: bool | None = None, walk_rate: int | None = None,
                 walk_filter: int = 0, labels=None):
        check_spp_seed(spp, seed)
        if emitter_samples is not None:
            _check_positive_int("emitter_samples", emitter_samples)
        if walk_rate is not None:
            _check_positive_int("walk_rate", walk_rate)
        self.scene, self.spp, self.seed = scene, spp, seed
        self.emitter_samples = emitter_samples
        self.stats = RenderStats()
        light = scene.light
        self._texture = None
        if isinstance(light, DistantLight):
            if method not in (None, "mitsuba"):
                raise InputError(f"method {method!r} applies to the device rung")
            self.method = "direct" if emitter_samples is not None else "path"
            inner = ({"type": "direct", "emitter_samples": emitter_samples, "bsdf_samples": 1,
                      "hide_emitters": True} if emitter_samples is not None else
                     {"type": "path", "max_depth": scene.max_depth, "hide_emitters": True})
            self.integrator = mi.load_dict({"type": "deterministic", "integrator": inner})
        elif isinstance(light, DeviceLight):
            self.method = method or "light_tracer"
            if self.method == "light_tracer":
                if emitter_samples is not None:
                    raise InputError("emitter_samples does not apply to the light tracer "
                                     "(spp counts light paths per pixel)")
                self.integrator = None  # the scene's ptracer
            elif self.method == "camera_side":
                problem = light.camera_side_problem()
                if problem:
                    raise InputError(problem)
                props = light.integrator_props()
                if mirror_scatters is not None:
                    props["mirror_scatters"] = mirror_scatters
                if object_interreflection is not None:
                    props["object_interreflection"] = object_interreflection
                n = scene.optics.projector_resolution
                self._texture = mi.load_dict({
                    "type": "bitmap", "bitmap": mi.Bitmap(np.zeros((n, n, 1), np.float32)),
                    "raw": True, "filter_type": "nearest", "wrap_mode": "clamp"})
                self._texture_params = mi.traverse(self._texture)
                kw = {"type": "device_pattern", **props, "projector_image": self._texture,
                      "projector_half_width_mm": float(scene.raster.half_width_mm),
                      "samples": emitter_samples or 1}
                self.integrator = mi.load_dict(kw)
                walk_rate = 4 if walk_rate is None else walk_rate
                if walk_rate > 1 and self.integrator.mirror_scatters > 1:
                    # the object point's own connection at spp, the walk's vertices at
                    # spp / rate (both read the one texture)
                    self.walk_spp = max(1, spp // walk_rate)
                    self.walk_integrator = mi.load_dict({**kw, "direct": False})
                    self.integrator = mi.load_dict({**kw, "mirror_scatters": 1})
            else:
                raise InputError(f"method must be 'light_tracer' or 'camera_side', "
                                 f"got {method!r}")
            if walk_rate is not None and self.method != "camera_side":
                raise InputError("walk_rate applies to the device rung's camera side")
        else:
            raise TypeError(f"cannot render a {type(scene).__name__}: it has no known light")
        if walk_rate is not None and not isinstance(light, DeviceLight):
            raise InputError("walk_rate applies to the device rung's camera side")
        self.walk_filter, self.labels = _walk_filter_setting(
            walk_filter, labels, has_walk=self.walk_integrator is not None,
            resolution=scene.resolution)

    walk_integrator = None  # the walk's own pass (device rung, camera side, walk_rate > 1)
    walk_spp = None

    @property
    def deterministic(self) -> bool:
        """Whether renders are bitwise reproducible (all but the light tracer)."""
        return self.integrator is not None

    def render_one(self, pattern: Pattern) -> np.ndarray:
        """Image (H, W) float32 [W/(sr·m²)] of the scene under one pattern."""
        t0 = time.perf_counter()
        seed = pattern_seed(self.seed, pattern.name)
        if self._texture is not None:
            img = self.scene.projector_image(pattern)
            if not np.any(img > 0):
                raise InputError(f"pattern {pattern.name!r} is zero everywhere: nothing to "
                                 "render")
            self._texture_params["data"] = mi.TensorXf(np.ascontiguousarray(img[..., None]))
            self._texture_params.update()
        else:
            self.scene.set_pattern(pattern)
        # integrator.render() rather than mi.render(), which wraps every exception of a Python
        # integrator into a generic one (it is made for differentiation, unused here)
        integrator = self.integrator or self.scene.scene.integrator()
        img = integrator.render(self.scene.scene, seed=seed, spp=self.spp)
        out = np.array(img, dtype=np.float32)[..., 0]
        if self.walk_integrator is not None:
            walk = np.array(self.walk_integrator.render(
                self.scene.scene, seed=pattern_seed(self.seed, pattern.name + "/walk"),
                spp=self.walk_spp), dtype=np.float32)[..., 0]
            if self.walk_filter:
                from .walk_filter import filtered_walk
                walk = filtered_walk(walk[None], self.labels, self.walk_filter)[0]
            out += walk
        self.stats.images += 1
        self.stats.seconds += time.perf_counter() - t0
        return out

    def render(self, patterns: Sequence[Pattern],
               progress: Callable[[int], None] | None = None) -> np.ndarray:
        """Images under each pattern (names unique), stacked (k, H, W) float32;
        ``progress(1)`` per image."""
        patterns = list(patterns)
        names = [p.name for p in patterns]
        if len(set(names)) != len(names):
            raise InputError("pattern names must be unique within one render call")
        n = self.scene.resolution
        out = np.empty((len(patterns), n, n), np.float32)
        for i, p in enumerate(patterns):
            out[i] = self.render_one(p)
            if progress is not None:
                progress(1)
        return out

    def describe(self) -> dict:
        if self.method == "direct":
            what = f"direct (emitter_samples={self.emitter_samples}, bsdf_samples=1), ordered"
        elif self.method == "path":
            what = f"path (max_depth={self.scene.max_depth}), ordered"
        elif self.method == "light_tracer":
            what = (f"ptracer (light tracing, max_depth={self.scene.light_path_depth}); atomic "
                    "splatting: not bit-reproducible")
        else:
            scatters = (self.integrator.mirror_scatters if self.walk_integrator is None
                        else self.walk_integrator.mirror_scatters)
            what = (f"device_pattern (camera side, {self.emitter_samples or 1} projector "
                    f"samples per pixel sample, {scatters} scattering events"
                    + ("" if self.walk_integrator is None else
                       f"; the walk's vertices at spp {self.walk_spp}")
                    + (f"; the walk filtered {self.walk_filter} px" if self.walk_filter else "")
                    + ")")
        return {"renderer": "per pattern", "integrator": what, "spp": self.spp,
                "seed": self.seed, "deterministic": self.deterministic,
                "sampler": getattr(self.scene, "sampler", "independent"), **versions()}


class OnePassRenderer:
    """All m basis images of a scene in one pass (module docstring).

    Parameters: ``spp`` camera samples per pixel, ``seed``; ``cap_samples`` light samples
    per cap and camera sample (cost ∝ m·spp·K); ``wide`` (True: each group of caps one wide
    kernel, traced once; False: one cap at a time, as before; default ``"auto"``: wide for
    small blocks — the same bits every way); distant rung: ``bsdf_sampling`` (MIS with
    one BSDF sample per camera sample), ``shadow_rays`` (False: the local rung); device
    rung: ``mirror_scatters`` (default ``optics.mirror_bounces``), ``mirror_connection``
    (``analytic``, the default, or ``traced``) and ``object_interreflection`` (default
    False, biased per cap: silver's worst cap on the default board 7–13 % low at 2 events;
    the commands render True with 4 events): :mod:`.integrators.device_field`;
    ``walk_rate`` (default 4): with more than one scattering event, the light the walk's
    vertices bring (after the first scattering: on the default board ≤ 1 % of a class's
    mean, ≤ 20 % of an outer cap's, and smooth) is rendered in a pass of its own at spp /
    walk_rate camera samples (at least 1; seed :func:`pattern_seed` (seed, "walk")), the
    object point's own connection at spp; 1 renders both in one pass. Both are unbiased;
    the walk's pass costs a quarter.
    ``walk_options``: how the walk through the objects is sampled (``device_field``'s
    ``vertex_mis``, ``object_branch``, ``object_splits``; :data:`WALK_OPTIONS`).
    ``walk_filter`` r [px] (with the walk's own pass): its images filtered within each
    class of ``labels`` (H, W) (:func:`.walk_filter.filtered_walk`): biased per pixel, a
    cap's class mean kept within 0.7 %.
    """

    def __init__(self, scene, *, spp: int = 64, seed: int = 0, cap_samples: int = 1,
                 bsdf_sampling: bool = False, shadow_rays: bool = True,
                 mirror_scatters: int | None = None, mirror_connection: str | None = None,
                 object_interreflection: bool | None = None, walk_rate: int | None = None,
                 wide: bool | str | None = None, walk_options: dict | None = None,
                 walk_filter: int = 0, labels=None):
        from .integrators.base import wide_setting
        from .integrators.props import basis_props
        check_spp_seed(spp, seed)
        _check_positive_int("cap_samples", cap_samples)
        self.scene, self.spp, self.seed = scene, spp, seed
        light = scene.light
        if light.projector is not None and light.projector.bits:
            # a γ mismatch alone is exact here: a cap's pixels emit q(c^(1/γ))^γ_true of
            # their calibration c (DeviceLight.integrator_props), 1 on the distant rung
            raise InputError("the one-pass renderer models a projector without quantisation; "
                             "with [projector] bits, render per pattern")
        props = {**basis_props(light.basis), "cap_samples": cap_samples}
        if wide is not None:
            try:
                props["wide"] = wide_setting(wide)
            except TypeError:
                raise InputError(f"wide must be true, false or 'auto', got {wide!r}") from None
        if isinstance(light, DistantLight):
            if (mirror_scatters, mirror_connection, object_interreflection,
                    walk_rate, walk_options) != (None,) * 5:
                raise InputError("mirror_scatters, mirror_connection, object_interreflection, "
                                 "walk_rate and walk_options apply to the device rung")
            if scene.max_depth != 2:
                raise InputError("the one-pass renderer computes direct light (max_depth 2)")
            self.integrator = mi.load_dict({"type": "reflectance_field", **props,
                                            "bsdf_sampling": bool(bsdf_sampling),
                                            "shadow_rays": bool(shadow_rays)})
        elif isinstance(light, DeviceLight):
            problem = light.camera_side_problem()
            if problem:
                raise InputError(problem)
            if bsdf_sampling or not shadow_rays:
                raise InputError("bsdf_sampling and shadow_rays apply to the distant rung")
            props.update(light.integrator_props())
            if mirror_scatters is not None:
                props["mirror_scatters"] = mirror_scatters
            if mirror_connection is not None:
                props["mirror_connection"] = mirror_connection
            if object_interreflection is not None:
                props["object_interreflection"] = object_interreflection
            props.update(_walk_options(walk_options))
            walk_rate = 4 if walk_rate is None else walk_rate
            _check_positive_int("walk_rate", walk_rate)
            self.integrator = mi.load_dict({"type": "device_field", **props})
            if walk_rate > 1 and self.integrator.mirror_scatters > 1:
                # the object point's own connection at spp, the walk's vertices at spp/rate
                self.walk_spp = max(1, spp // walk_rate)
                self.walk_seed = pattern_seed(seed, "walk")
                self.walk_integrator = mi.load_dict({"type": "device_field", **props,
                                                     "direct": False})
                self.integrator = mi.load_dict({"type": "device_field", **props,
                                                "mirror_scatters": 1})
        else:
            raise TypeError(f"cannot render a {type(scene).__name__}: it has no known light")
        self.walk_filter, self.labels = _walk_filter_setting(
            walk_filter, labels, has_walk=self.walk_integrator is not None,
            resolution=scene.resolution)
        self.stats = RenderStats()

    walk_integrator = None  # the walk's own pass (device rung, walk_rate > 1)
    walk_spp = walk_seed = None

    def chunks(self, rows: int | None = None, samples_per_chunk: int = 1 << 22
               ) -> list[tuple[int, int]]:
        """Row ranges of ``rows`` rows (default: roughly ``samples_per_chunk`` camera
        samples) — the unit of progress and of resume; the image does not depend on them."""
        n = self.scene.resolution
        rows = rows or max(1, min(n, samples_per_chunk // max(1, n * self.spp)))
        return [(r0, min(n, r0 + rows)) for r0 in range(0, n, rows)]

    def render_basis(self, *, parts=None, progress: Callable[[int], None] | None = None,
                     rows_per_part: int | None = None) -> np.ndarray:
        """The m basis images, (m, H, W) float32 [W/(sr·m²)] per unit (calibrated) cap
        radiance. With ``parts`` (:class:`catadioptric.simulator.files.series.SeriesParts`) every block of rows
        is saved when done and loaded instead of rendered when already there (resume);
        ``progress(rows)`` after each block."""
        t0 = time.perf_counter()
        n = self.scene.resolution
        m = len(self.integrator.channel_names())
        keep = self.walk_filter > 0  # the walk's images kept apart until they are filtered
        out = np.empty((n, n, 2 * m if keep else m), np.float32)
        rendered = 0
        for r0, r1 in self.chunks(rows_per_part):
            key = f"rows_{r0:05d}_{r1:05d}"
            if parts is not None and parts.done(key):
                out[r0:r1] = parts.load(key)
            else:
                t = self.integrator.render_rows(self.scene.scene, seed=self.seed, spp=self.spp,
                                                rows=(r0, r1))
                out[r0:r1, :, :m] = np.array(t, dtype=np.float32)
                if self.walk_integrator is not None:
                    w = np.array(self.walk_integrator.render_rows(
                        self.scene.scene, seed=self.walk_seed, spp=self.walk_spp,
                        rows=(r0, r1)), dtype=np.float32)
                    if keep:
                        out[r0:r1, :, m:] = w
                    else:
                        out[r0:r1] += w
                rendered += r1 - r0
                if parts is not None:
                    parts.save(key, out[r0:r1])
            if progress is not None:
                progress(r1 - r0)
        images = np.moveaxis(out, -1, 0)
        if keep:
            from .walk_filter import filtered_walk
            images = images[:m] + filtered_walk(images[m:], self.labels, self.walk_filter)
        self.stats.images += m if rendered else 0
        self.stats.seconds += time.perf_counter() - t0
        return np.ascontiguousarray(images, dtype=np.float32)

    def describe(self) -> dict:
        walk = ({} if self.walk_integrator is None else
                {"walk_integrator": str(self.walk_integrator).strip(),
                 "walk_spp": self.walk_spp, "walk_seed": self.walk_seed,
                 **({"walk_filter_px": self.walk_filter} if self.walk_filter else {})})
        return {"renderer": "one pass", "integrator": str(self.integrator).strip(),
                "spp": self.spp, "seed": self.seed, **walk, "deterministic": True,
                "sampler": getattr(self.scene, "sampler", "independent"), **versions()}
