"""The scene ready to render (:class:`Setup`): the scene file's device, basis and object
built into a Mitsuba scene, with the labels of what the camera sees."""
from __future__ import annotations

import dataclasses

import numpy as np

from catadioptric.simulator.optics.geometry import DeviceGeometry
from catadioptric.simulator.optics.patterns import BasisPatterns

from catadioptric.pipeline.settings import ConfigError, SceneConfig


@dataclasses.dataclass
class Setup:
    """A scene ready to render: configuration, device, basis, object, Mitsuba scene and the
    ground-truth labels from what the camera sees."""

    cfg: SceneConfig
    rung: str
    geometry: DeviceGeometry
    basis: BasisPatterns
    obj: object  # scenes: PCB, GerberBoard or MeshObjects
    scene: object  # catadioptric.simulator.rendering.scene.DistantScene or DeviceScene
    labels: np.ndarray  # (H, W) int8: class, MIXED (-1) or BACKGROUND (-2)
    #: labelled shape id → camera rays (label_supersample² per pixel) that hit it first
    seen: dict = dataclasses.field(default_factory=dict)

    @property
    def classes(self) -> tuple:
        return tuple(self.obj.classes)

    @property
    def mask(self) -> np.ndarray:
        """Scored pixels (flattened): a single class, neither mixed nor background."""
        return self.labels.ravel() >= 0

    @property
    def y(self) -> np.ndarray:
        return self.labels.ravel()[self.mask].astype(int)

    @property
    def resolution(self) -> int:
        return self.scene.resolution

    def pixel_counts(self) -> dict:
        lab = self.labels.ravel()
        return {"scored": int(self.mask.sum()), "mixed": int((lab == -1).sum()),
                "background": int((lab == -2).sum()),
                "per_class": {c: int((lab == k).sum()) for k, c in enumerate(self.classes)}}

    def describe(self) -> dict:
        return {"rung": self.rung, "device": self.geometry.to_dict(),
                "basis": self.basis.to_dict(), "scene": self.scene.describe(),
                "object": self.obj.describe(), "classes": list(self.classes),
                "pixels": self.pixel_counts(), "description": self.cfg.description}


def basis_of(cfg: SceneConfig, geometry: DeviceGeometry | None = None) -> BasisPatterns:
    """The basis of a validated configuration (m caps of δ over the device's band): cheap,
    so that patterns can be checked against it before the scene is built. ``geometry``:
    the configuration's device, when the caller has it."""
    return cfg.basis.patterns(geometry or cfg.device)


def build_setup(cfg: SceneConfig, *, rung: str | None = None, obj=None) -> Setup:
    """The scene of a validated configuration on ``rung`` (default: the file's
    ``[render] rung``, resolved: ``auto`` is the commands' to resolve, with
    :func:`catadioptric.pipeline.rung.resolve_rung`). ``local`` is the distant scene rendered without
    shadow rays. ``obj``: another instance of the object (e.g. a second
    board) instead of the file's."""
    from catadioptric.scenes import build_object
    from catadioptric.simulator.rendering.scene import DeviceScene, DistantScene

    rung = rung or cfg.render.rung
    if rung == "auto":
        raise ConfigError("[render] rung = auto: resolve it first "
                          "(catadioptric.pipeline.rung.resolve_rung), or pass rung=")
    geometry = cfg.device
    basis = basis_of(cfg, geometry)
    obj = obj if obj is not None else build_object(cfg.object)
    projector = None if cfg.projector.is_ideal else cfg.projector
    c, r = cfg.camera, cfg.render
    shapes = obj.mitsuba_shapes()
    if rung in ("device", "collimated"):
        scene = DeviceScene(shapes, basis, geometry=geometry, optics=cfg.optics, rung=rung,
                            resolution=c.resolution, field_mm=c.field_mm,
                            max_depth=r.max_depth, projector=projector)
    elif rung in ("distant", "local"):
        scene = DistantScene(shapes, basis, resolution=c.resolution, field_mm=c.field_mm,
                             envmap_width=r.envmap_width, max_depth=r.max_depth,
                             projector=projector)
    else:
        raise ConfigError(f"unknown rung {rung!r}; expected distant, local, collimated or "
                          "device")
    seen = check_in_view(scene, obj, cfg)
    labels = scene.pixel_labels(obj.shape_labels(), r.label_supersample)
    return Setup(cfg, rung, geometry, basis, obj, scene, labels, seen)


def object_specs(obj) -> dict:
    """Shape id → the scene file's entry of a mesh object (with ``mesh_file``, its file's
    name); empty for the built-in boards."""
    import os
    return {o.get("name"): {**o, "mesh_file": os.path.basename(str(o["mesh"]))
                            if o.get("mesh") else None}
            for o in obj.describe().get("objects", [])}


def check_in_view(scene, obj, cfg: SceneConfig) -> dict:
    """Every labelled object must be seen by the camera: refused before anything renders,
    by name, with the field's extent. Returns ``{shape id: camera rays that hit it}``."""
    hits = scene.shape_hits(list(obj.shape_labels()), cfg.render.label_supersample)
    unseen = [k for k, n in hits.items() if n == 0]
    if unseen:
        spec = object_specs(obj)

        def name(k):
            o = spec.get(k, {})
            what = [o["mesh_file"]] if o.get("mesh_file") else []
            what += [f"label {o['label']!r}"] if o.get("label") else []
            return repr(k) + (f" ({', '.join(what)})" if what else "")
        h = 0.5 * cfg.camera.field_mm
        raise ConfigError(
            f"object(s) {', '.join(name(k) for k in unseen)} not seen by the camera: outside "
            f"the field of view, x, y in [{-h:g}, {h:g}] mm around F ([camera] field_mm = "
            f"{cfg.camera.field_mm:g}), or hidden behind another object")
    return hits


def check_classes(setup: Setup, *, minimum: int = 2) -> None:
    """Every labelled class must be seen in the image, and at least ``minimum`` classes."""
    counts = setup.pixel_counts()["per_class"]
    unseen = [c for c, n in counts.items() if n == 0]
    if unseen:
        raise ConfigError(f"class(es) {unseen} cover no scored pixel: the object is outside "
                          f"the field of view ({setup.cfg.camera.field_mm} mm) or smaller "
                          "than a pixel")
    if len(counts) < minimum:
        raise ConfigError(f"the scene has {len(counts)} labelled class(es); at least "
                          f"{minimum} are needed")
