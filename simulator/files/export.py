"""Export to plain Mitsuba: binary PLY meshes and a Mitsuba 3 XML scene file.

:func:`write_scene_xml` turns a ``mi.load_dict``-style dictionary into XML. Values may be
bool, int, float, str, nested plugin dicts, ``mi.Bitmap`` (written as an EXR file beside the
XML) and ``mi.ScalarTransform4f`` / 4×4 arrays (``<matrix>``). In-memory meshes cannot be
written as XML: pass ``{"type": "ply", "filename": ...}`` shapes (see :func:`write_ply`).
"""
from __future__ import annotations

import os
from xml.sax.saxutils import quoteattr

import numpy as np

from ..errors import InputError
from .io import atomic_path

#: plugin type → XML element (category)
CATEGORY = {
    "diffuse": "bsdf", "roughplastic": "bsdf", "plastic": "bsdf", "roughconductor": "bsdf",
    "conductor": "bsdf", "blendbsdf": "bsdf", "normalmap": "bsdf", "dielectric": "bsdf",
    "twosided": "bsdf", "bitmap": "texture", "checkerboard": "texture", "envmap": "emitter",
    "constant": "emitter", "directionalarea": "emitter", "projector": "emitter",
    "ply": "shape", "obj": "shape", "rectangle": "shape", "disk": "shape",
    "orthographic": "sensor", "perspective": "sensor", "hdrfilm": "film", "box": "rfilter",
    "gaussian": "rfilter", "independent": "sampler", "multijitter": "sampler",
    "stratified": "sampler", "path": "integrator", "direct": "integrator",
    "ptracer": "integrator",
}


def write_ply(path, vertices, faces, uv=None) -> None:
    """Binary little-endian PLY with positions, optional texture coordinates, no normals
    (Mitsuba then shades flat with face normals, as the in-memory meshes do)."""
    v = np.asarray(vertices, np.float32)
    f = np.asarray(faces, np.int32)
    props = ["property float x", "property float y", "property float z"]
    cols = [v]
    if uv is not None:
        props += ["property float u", "property float v"]
        cols.append(np.asarray(uv, np.float32))
    verts = np.ascontiguousarray(np.concatenate(cols, axis=1), dtype="<f4")
    header = "\n".join(["ply", "format binary_little_endian 1.0", f"element vertex {len(v)}",
                        *props, f"element face {len(f)}", "property list uchar int vertex_indices",
                        "end_header"]) + "\n"
    tri = np.zeros(len(f), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    tri["n"] = 3
    tri["i"] = f
    with atomic_path(path, suffix=".ply") as tmp:
        with open(tmp, "wb") as fh:
            fh.write(header.encode("ascii"))
            fh.write(verts.tobytes())
            fh.write(tri.tobytes())


def _matrix(value) -> np.ndarray:
    m = np.asarray(getattr(value, "matrix", value), dtype=float)
    return m.reshape(4, 4)


class _Writer:
    def __init__(self, folder):
        self.folder = folder
        self.written: dict[bytes, str] = {}  # content digest → file, so shared maps go once

    def bitmap(self, bmp) -> str:
        import hashlib

        import mitsuba as mi
        arr = np.ascontiguousarray(np.array(bmp, dtype=np.float32))
        key = hashlib.sha1(arr.tobytes() + str(arr.shape).encode()).digest()
        if key in self.written:
            return self.written[key]
        os.makedirs(os.path.join(self.folder, "textures"), exist_ok=True)
        rel = os.path.join("textures", f"bitmap_{len(self.written) + 1:03d}.exr")
        with atomic_path(os.path.join(self.folder, rel), suffix=".exr") as tmp:
            mi.Bitmap(arr).write(tmp)
        self.written[key] = rel
        return rel

    def element(self, d: dict, name: str | None, indent: int) -> list[str]:
        t = d["type"]
        if t not in CATEGORY:
            raise InputError(f"export: no XML category known for plugin type {t!r}")
        pad = "    " * indent
        head = f'{pad}<{CATEGORY[t]} type={quoteattr(t)}'
        if name is not None:
            head += f" name={quoteattr(name)}"
        lines = [head + ">"]
        for k, v in d.items():
            if k == "type":
                continue
            lines += self.value(k, v, indent + 1)
        lines.append(f"{pad}</{CATEGORY[t]}>")
        return lines

    def value(self, k, v, indent) -> list[str]:
        import mitsuba as mi
        pad = "    " * indent
        if isinstance(v, dict):
            return self.element(v, k, indent)
        if isinstance(v, bool):
            return [f'{pad}<boolean name={quoteattr(k)} value="{str(v).lower()}"/>']
        if isinstance(v, (int, np.integer)):
            return [f'{pad}<integer name={quoteattr(k)} value="{int(v)}"/>']
        if isinstance(v, (float, np.floating)):
            return [f'{pad}<float name={quoteattr(k)} value="{float(v)!r}"/>']
        if isinstance(v, str):
            return [f"{pad}<string name={quoteattr(k)} value={quoteattr(v)}/>"]
        if isinstance(v, mi.Bitmap):
            return [f"{pad}<string name=\"filename\" value={quoteattr(self.bitmap(v))}/>"]
        if isinstance(v, (mi.ScalarTransform4f, np.ndarray)) or hasattr(v, "matrix"):
            vals = " ".join(repr(float(x)) for x in _matrix(v).ravel())
            return [f'{pad}<transform name={quoteattr(k)}>', f'{pad}    <matrix value="{vals}"/>',
                    f"{pad}</transform>"]
        raise InputError(f"export: cannot write parameter {k!r} of type {type(v).__name__}")


def write_scene_xml(path, scene: dict) -> None:
    """Write a scene dictionary (``type: scene``) as Mitsuba 3 XML, atomically."""
    folder = os.path.dirname(os.path.abspath(path))
    w = _Writer(folder)
    lines = ['<scene version="3.0.0">']
    for k, v in scene.items():
        if k == "type":
            continue
        if not isinstance(v, dict):
            raise InputError(f"export: top-level entry {k!r} must be a plugin dict")
        lines += w.element(v, None, 1)
    lines.append("</scene>")
    with atomic_path(path, suffix=".xml") as tmp:
        with open(tmp, "w") as f:
            f.write("\n".join(lines) + "\n")
