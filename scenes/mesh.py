"""Mitsuba meshes from vertex and face arrays, as every object (:mod:`.pcb`, :mod:`.gerber`,
:mod:`.objects`) builds its shapes."""
from __future__ import annotations


def mitsuba_mesh(name: str, vertices, faces, bsdf: dict, *, uv=None, normals=None):
    """A Mitsuba mesh (``mi.Mesh``) named ``name`` from vertex positions [mm] and triangles,
    with the BSDF dict attached, optional texture coordinates (n, 2) and vertex normals
    (n, 3) (without normals Mitsuba shades each facet flat). A normal- or bump-mapped BSDF is
    wrapped in ``adjoint`` (:mod:`catadioptric.simulator.rendering.adjoint_bsdf`), so that the
    light tracer renders what the camera side does."""
    import numpy as np

    from catadioptric.simulator.rendering.adjoint_bsdf import wrap
    from catadioptric.simulator.runtime import mi
    v = np.asarray(vertices, np.float32)
    f = np.asarray(faces, np.uint32)
    props = mi.Properties()
    props["bsdf"] = wrap(bsdf)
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
