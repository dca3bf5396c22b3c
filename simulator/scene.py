"""The scene: a thin wrapper over ``mi.Scene`` whose pattern is changed through ``mi.traverse``.

Rung implemented here: *distant* — the object lit by an environment map holding L(ω)
(the paper's eq. 2), seen by an orthographic camera looking down the optical axis (−z), as
the device's camera does through the mirror hole. Lengths in [mm]; radiance in relative
units [W/(sr·m²)] (a pattern value of 1 is the projector's full, calibrated output).
"""
from __future__ import annotations

import numpy as np

from .patterns import ENVMAP_TO_WORLD, BasisPatterns, EnvmapRaster, Pattern, uniform_pattern
from .runtime import mi

class DistantScene:
    """Object + envmap emitter + orthographic camera, one ``mi.Scene`` built once.

    Parameters
    ----------
    object_shapes:
        ``{name: mi.Shape or dict}`` of the object at F (e.g. :meth:`scenes.pcb.PCB.mitsuba_shapes`).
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
        interreflection); :class:`simulator.render.Renderer` may use another integrator.
    sampler:
        Mitsuba sampler; ``multijitter`` (stratified) gave 3–5× less noise than
        ``independent`` at equal spp on the PCB under cap patterns.
    """

    rung = "distant"

    def __init__(self, object_shapes: dict, basis: BasisPatterns, *, resolution: int = 128,
                 field_mm: float = 18.0, envmap_width: int = 512, max_depth: int = 3,
                 sampler: str = "multijitter", projector=None):
        if not (isinstance(resolution, int) and 4 <= resolution <= 8192):
            raise ValueError(f"resolution must be an integer in [4, 8192] px, got {resolution!r}")
        if not (isinstance(field_mm, (int, float)) and field_mm > 0):
            raise ValueError(f"field_mm must be a positive number [mm], got {field_mm!r}")
        if not (isinstance(max_depth, int) and max_depth >= 2):
            raise ValueError(f"max_depth must be an integer >= 2, got {max_depth!r}")
        self.basis = basis
        self.resolution = resolution
        self.field_mm = float(field_mm)
        self.max_depth = max_depth
        self.sampler = sampler
        self.projector = projector  # simulator.camera.ProjectorModel or None (ideal)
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

    def _envmap_data(self, pattern: Pattern) -> np.ndarray:
        """The envmap tensor Mitsuba 3.9 keeps: H × (W + 2) × 3, periodic columns padded."""
        img = self.raster.image(pattern)
        if self.projector is not None:
            img = self.projector.emitted(img)
        padded = np.concatenate([img[:, -1:], img, img[:, :1]], axis=1)
        return np.ascontiguousarray(np.repeat(padded[..., None], 3, axis=2), dtype=np.float32)

    def set_pattern(self, pattern: Pattern) -> None:
        """Show ``pattern`` (update the envmap through ``mi.traverse``; no rebuild)."""
        if not isinstance(pattern, Pattern):
            raise TypeError(f"expected a Pattern, got {type(pattern).__name__}")
        data = self._envmap_data(pattern)
        if not np.any(data > 0):
            raise ValueError(f"pattern {pattern.name!r} is zero everywhere: nothing to render")
        self.params[self._key] = mi.TensorXf(data)
        self.params.update()
        self.pattern = pattern

    def export_dict(self, shapes: dict) -> dict:
        """The scene as a plain dictionary (for :func:`simulator.export.write_scene_xml`):
        camera, integrator and the envmap of the current pattern, plus ``shapes`` (which must
        be file-based, e.g. ``ply``)."""
        d = dict(self._base)
        em = dict(d["emitter"])
        em["bitmap"] = mi.Bitmap(self._envmap_data(self.pattern)[:, 1:-1])
        em["to_world"] = ENVMAP_TO_WORLD
        d["emitter"] = em
        d.update(shapes)
        return d

    @property
    def sensor(self):
        return self.scene.sensors()[0]

    def pixel_points(self, supersample: int = 4) -> np.ndarray:
        """Where camera rays through an s×s grid in each pixel hit the plane z = 0 [mm].

        Returns (H, W, s², 2) board coordinates (x, y), taken from the Mitsuba sensor itself so
        that labels and images share one pixel mapping.
        """
        n, s = self.resolution, supersample
        g = (np.arange(s) + 0.5) / s
        sub = np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)  # (s², [dy, dx])
        rows, cols = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
        px = (cols[..., None] + sub[None, None, :, 1]) / n
        py = (rows[..., None] + sub[None, None, :, 0]) / n
        pos = mi.Point2f(px.ravel().astype(np.float32), py.ravel().astype(np.float32))
        ray, _ = self.sensor.sample_ray(0.0, 0.5, pos, mi.Point2f(0.5, 0.5))
        o = np.array(ray.o)
        dvec = np.array(ray.d)
        t = -o[2] / dvec[2]
        xy = (o[:2] + t * dvec[:2]).T
        return xy.reshape(n, n, s * s, 2)

    def describe(self) -> dict:
        return {"rung": self.rung, "resolution": self.resolution, "field_mm": self.field_mm,
                "envmap_shape": list(self.raster.shape), "max_depth": self.max_depth,
                "integrator": "path", "camera": "orthographic, looking down -z, box filter"}
