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


def mitsuba_mesh(name: str, vertices, faces, bsdf: dict, *, uv=None, normals=None):
    """A Mitsuba mesh (``mi.Mesh``) named ``name`` from vertex positions [mm] and triangles,
    with the BSDF dict attached, optional texture coordinates (n, 2) and vertex normals
    (n, 3) (without normals Mitsuba shades each facet flat)."""
    import numpy as np

    from catadioptric.simulator.runtime import mi
    v = np.asarray(vertices, np.float32)
    f = np.asarray(faces, np.uint32)
    props = mi.Properties()
    props["bsdf"] = mi.load_dict(bsdf)
    m = mi.Mesh(name, v.shape[0], f.shape[0], props=props,
                has_vertex_normals=normals is not None, has_vertex_texcoords=uv is not None)
    params = mi.traverse(m)
    params["vertex_positions"] = mi.Float(v.ravel())
    params["faces"] = mi.UInt32(f.ravel())
    if uv is not None:
        params["vertex_texcoords"] = mi.Float(np.asarray(uv, np.float32).ravel())
    if normals is not None:
        params["vertex_normals"] = mi.Float(np.asarray(normals, np.float32).ravel())
    params.update()
    return m
