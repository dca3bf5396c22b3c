"""Objects to inspect: the built-in synthetic PCB (:mod:`.pcb`), boards from Gerber layers
(:mod:`.gerber`), and meshes of one's own with materials from the library
(:mod:`.objects`, :mod:`.materials`). Scene files: ``scenes/*.toml`` and the suite of scenes
that stress the method, ``scenes/suite/``.

Every object offers the same small interface (what the application layer needs):

- ``classes`` — the class names, index = label value;
- ``mitsuba_shapes()`` — ``{shape id: mi.Shape}`` with BSDFs attached;
- ``shape_labels()`` — ``{shape id: class index}`` (shapes absent are background, not
  scored); the ground truth per pixel comes from what the camera sees
  (:meth:`catadioptric.simulator.rendering.scene.DistantScene.pixel_labels`);
- ``export_meshes(folder)`` — ``{shape id: (PLY path, BSDF dict)}`` for plain Mitsuba;
- ``describe()`` — a JSON-able description for metadata.
"""
from __future__ import annotations

from catadioptric.simulator.errors import InputError


def normalise_object(kind: str, spec, *, base: str) -> dict:
    """Validate the object section of a scene file (``pcb``, ``gerber`` or ``object``);
    returns ``{"kind": …, …}`` with paths made absolute (relative to ``base``)."""
    if kind == "pcb":
        from .pcb import PCBParams
        if not isinstance(spec, dict):
            raise InputError("[pcb] must be a table")
        PCBParams.from_dict(spec)
        return {"kind": "pcb", "params": dict(spec)}
    if kind == "gerber":
        from .gerber import normalise
        return normalise(spec, base=base)
    if kind == "object":
        from .objects import normalise
        return normalise(spec, base=base)
    raise InputError(f"unknown object kind {kind!r}")


def build_object(spec: dict):
    """The object of a normalised spec (:func:`normalise_object`)."""
    kind = spec["kind"]
    if kind == "pcb":
        from .pcb import PCB, PCBParams
        return PCB(PCBParams.from_dict(spec["params"]))
    if kind == "gerber":
        from .gerber import GerberBoard
        return GerberBoard(spec)
    if kind == "meshes":
        from .objects import MeshObjects
        return MeshObjects(spec)
    raise InputError(f"unknown object kind {kind!r}")


def shipped_scene(name: str) -> str:
    """The path of a scene file shipped with the package: ``pcb.toml``, ``suite/<name>.toml``
    or ``calibration/target.toml`` (the calibration target of ``catadioptric calibrate``)."""
    import os
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), name)
    if not os.path.isfile(path):
        raise InputError(f"no shipped scene {name!r}")
    return path
