"""Objects of one's own: meshes (PLY, OBJ, STL, GLB, … read with trimesh) with materials from
the library (:mod:`.materials`) or inline Mitsuba BSDFs, and class labels.

A scene file lists them as ``[[object]]`` entries::

    [[object]]
    mesh = "part.stl"             # relative to the scene file
    units = "mm"                  # mm (default), um, cm, m, in
    transform = { translate_mm = [0, 0, 0], rotate_deg = [0, 0, 30], scale = 1.0 }
    material = "aluminium_brushed"  # a library name, or an inline BSDF table
    variation = { albedo_rel_std = 0.1, alpha_log_std = 0.3, scale_mm = 0.3, seed = 1,
                  pose_jitter_deg = 1.0, pose_jitter_mm = 0.2,       # from part to part
                  part_albedo_rel_std = 0.1, part_alpha_log_std = 0.2 }
    brush_direction_deg = 45      # tangent direction (α_u of anisotropic BSDFs) [deg]
    label = "brushed_45"          # class name; no label = background, not scored
    name = "plate"                # shape id (default object_<i>)
    smooth = false                # vertex normals from the mesh (default: flat facets)

The transform is applied after the unit scale: scale, then rotations about x, y, z (in that
order, degrees), then the translation [mm]; or ``matrix`` (4×4, row-major, [mm]) alone.
Texture coordinates are planar: (x, y) over the square that holds every object, rotated by
``brush_direction_deg`` (so that u runs along the brushing). The optical axis is +z, the
focus F is the origin: put the surface to inspect near z = 0.
"""
from __future__ import annotations

import math
import os

import numpy as np

from catadioptric.simulator import checks as ck
from catadioptric.simulator.errors import InputError

from . import materials

UNITS = {"mm": 1.0, "um": 1e-3, "cm": 10.0, "m": 1000.0, "in": 25.4}
KEYS = {"mesh", "units", "transform", "material", "variation", "label", "name", "smooth",
        "brush_direction_deg", "albedo"}
VARIATION_KEYS = {"albedo_rel_std", "alpha_log_std", "scale_mm", "seed", "pose_jitter_deg",
                  "pose_jitter_mm", "part_albedo_rel_std", "part_alpha_log_std"}
TRANSFORM_KEYS = {"translate_mm", "rotate_deg", "scale", "matrix"}
#: meshes above this are refused (memory: ≈ 100 bytes per face in trimesh and Mitsuba)
MAX_FACES = 20_000_000
MAX_FILE_BYTES = 2 << 30


#: Types and ranges of the variation table's keys (also used by [gerber.variation]):
#: within a part (albedo_rel_std, alpha_log_std, scale_mm: random fields over it) and
#: from part to part (part_*: each part's mean albedo and α, :func:`materials.part_scales`).
VARIATION_CHECKS = {"albedo_rel_std": ck.num(0, 1), "alpha_log_std": ck.num(0, 3),
                    "scale_mm": ck.num(0, 100, open_lo=True), "seed": ck.seed(),
                    "part_albedo_rel_std": ck.num(0, 0.5), "part_alpha_log_std": ck.num(0, 1)}
#: A mesh object's pose from part to part (:meth:`MeshObjects.another`): the standard
#: deviation of a rotation about the optical axis [deg] and of a shift across it [mm].
POSE_CHECKS = {"pose_jitter_deg": ck.num(0, 45), "pose_jitter_mm": ck.num(0, 10)}
#: |translation| ≤ 1 m, |angle| ≤ 10 turns, scale ≤ 10⁴, matrix entries ≤ 10⁶.
TRANSFORM_CHECKS = {"translate_mm": ck.num_list(-1000, 1000, n=3),
                    "rotate_deg": ck.num_list(-3600, 3600, n=3),
                    "scale": ck.num_list(0, 1e4, n=3, open_lo=True),
                    "matrix": ck.num_list(-1e6, 1e6, n=16)}
ENTRY_CHECKS = {"smooth": ck.boolean(), "brush_direction_deg": ck.num(-3600, 3600),
                "albedo": ck.num(0, 1, open_lo=True, open_hi=True),
                "label": ck.text(max_len=200), "name": ck.text(max_len=200),
                "units": ck.one_of(*UNITS), "mesh": ck.text(max_len=4096)}


def _err(i, msg):
    return ValueError(f"[[object]] #{i + 1}: {msg}")


def _check(values: dict, table: dict, i: int, prefix: str = "") -> None:
    try:
        ck.check_fields(values, table, prefix)
    except InputError as e:
        raise _err(i, str(e)) from None


def _check_transform(t, i):
    if not isinstance(t, dict):
        raise _err(i, f"transform must be a table, got {t!r}")
    unknown = set(t) - TRANSFORM_KEYS
    if unknown:
        raise _err(i, f"unknown transform key(s) {sorted(unknown)}; expected "
                      f"{sorted(TRANSFORM_KEYS)}")
    t = dict(t)
    if "matrix" in t:
        if len(t) > 1:
            raise _err(i, "transform: give either matrix or translate/rotate/scale")
        m = t["matrix"]
        if isinstance(m, list) and m and all(isinstance(r, list) for r in m):
            t["matrix"] = [x for row in m for x in row]
    if "scale" in t and ck.is_num(t["scale"]):
        t["scale"] = [t["scale"]] * 3
    _check(t, TRANSFORM_CHECKS, i, "transform.")
    return {k: [float(x) for x in v] for k, v in t.items()}


def normalise(entries, *, base: str) -> dict:
    """Validate ``[[object]]`` entries; returns ``{"kind": "meshes", "objects": […],
    "classes": […]}`` with absolute mesh paths and the class names in order of appearance."""
    if isinstance(entries, dict):
        entries = [entries]
    if not isinstance(entries, list) or not entries:
        raise InputError("[[object]] entries must be tables")
    objects, classes, names = [], [], set()
    for i, e in enumerate(entries):
        if not isinstance(e, dict):
            raise _err(i, "must be a table")
        unknown = set(e) - KEYS
        if unknown:
            raise _err(i, f"unknown key(s) {sorted(unknown)}; expected {sorted(KEYS)}")
        if "mesh" not in e:
            raise _err(i, "needs mesh = \"<file>\"")
        _check(e, ENTRY_CHECKS, i)
        path = e["mesh"] if os.path.isabs(e["mesh"]) else os.path.join(base, e["mesh"])
        if not os.path.isfile(path):
            raise _err(i, f"mesh file not found: {path}")
        units = e.get("units", "mm")
        try:
            materials.lookup(e.get("material", "paint_matte"))
        except ValueError as err:
            raise _err(i, str(err)) from None
        var = e.get("variation", {})
        if not isinstance(var, dict) or set(var) - VARIATION_KEYS:
            raise _err(i, f"variation must be a table of {sorted(VARIATION_KEYS)}")
        _check(var, {**VARIATION_CHECKS, **POSE_CHECKS}, i, "variation.")
        if var.get("part_albedo_rel_std") and not materials.has_albedo(
                e.get("material", "paint_matte")):
            raise _err(i, f"variation.part_albedo_rel_std: material {e.get('material')!r} has "
                          "no albedo to spread (a conductor: spread its α instead)")
        label = e.get("label")
        name = e.get("name", f"object_{i}")
        if name in names:
            raise _err(i, f"name must be unique, got {name!r} twice")
        names.add(name)
        if label is not None and label not in classes:
            classes.append(label)
        objects.append({"mesh": os.path.abspath(path), "units": units,
                        "transform": _check_transform(e.get("transform", {}), i),
                        "material": e.get("material", "paint_matte"), "variation": dict(var),
                        "label": label, "name": name, "smooth": bool(e.get("smooth", False)),
                        "brush_direction_deg": float(e.get("brush_direction_deg", 0.0)),
                        "albedo": e.get("albedo")})
    if len(classes) < 2:
        raise InputError(f"[[object]]: {len(classes)} labelled class(es) {classes}; at least "
                         "two are needed (objects without a label are background)")
    return {"kind": "meshes", "objects": objects, "classes": classes}


def transform_matrix(t: dict, unit: float = 1.0) -> np.ndarray:
    """The 4×4 matrix [mm] of a normalised ``transform`` table over a mesh in ``unit``
    [mm per mesh unit]: scale, rotations about x, y, z [deg], then the translation [mm]."""
    if "matrix" in t:
        m = np.array(t["matrix"], float).reshape(4, 4)
        return m @ np.diag([unit, unit, unit, 1.0])
    m = np.diag([unit, unit, unit, 1.0])
    m = np.diag(list(t.get("scale", [1.0, 1.0, 1.0])) + [1.0]) @ m
    for axis, deg in zip(range(3), t.get("rotate_deg", [0.0, 0.0, 0.0])):
        a = math.radians(deg)
        c, s = math.cos(a), math.sin(a)
        r = np.eye(4)
        i, j = [(1, 2), (2, 0), (0, 1)][axis]
        r[i, i], r[i, j], r[j, i], r[j, j] = c, -s, s, c
        m = r @ m
    m[:3, 3] += t.get("translate_mm", [0.0, 0.0, 0.0])
    return m


def _jittered(o: dict, seed: int, k: int) -> dict:
    """The transform of object ``o`` with the pose of instance k composed after it: a
    rotation about z (the optical axis, through F) and a shift in x and y, drawn from
    (seed, k). Returns (the transform, the rotation [deg])."""
    rng = np.random.default_rng([seed, k, 0x905E])
    var = o["variation"]
    a = math.radians(rng.normal(0.0, float(var.get("pose_jitter_deg", 0.0))))
    dx, dy = rng.normal(0.0, float(var.get("pose_jitter_mm", 0.0)), 2)
    j = np.eye(4)
    j[0, 0], j[0, 1], j[1, 0], j[1, 1] = math.cos(a), -math.sin(a), math.sin(a), math.cos(a)
    j[0, 3], j[1, 3] = dx, dy
    return composed_transform(o, j), math.degrees(a)


def composed_transform(o: dict, pose: np.ndarray) -> dict:
    """The ``transform`` table of object ``o`` with ``pose`` (4×4 [mm], about F) applied after
    its own, as a matrix over the mesh's units (the scene file's form)."""
    unit = UNITS[o["units"]]
    m = pose @ transform_matrix(o["transform"], unit) @ np.diag([1 / unit] * 3 + [1.0])
    return {"matrix": [float(x) for x in m.ravel()]}


def load_mesh(path: str):
    """One triangle mesh from a file (scenes are flattened), with clear errors."""
    import trimesh
    size = os.path.getsize(path)
    if size > MAX_FILE_BYTES:
        raise InputError(f"{path}: {size / 2**30:.1f} GiB is more than this tool loads "
                         f"({MAX_FILE_BYTES / 2**30:.0f} GiB); decimate the mesh")
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as e:  # trimesh raises many types for unreadable files
        raise InputError(f"{path}: cannot read as a mesh ({type(e).__name__}: {e})") from None
    if not hasattr(mesh, "faces") or len(mesh.faces) == 0:
        raise InputError(f"{path}: the mesh has no faces")
    if len(mesh.faces) > MAX_FACES:
        raise InputError(f"{path}: {len(mesh.faces)} faces exceed {MAX_FACES}; decimate it")
    if not np.all(np.isfinite(mesh.vertices)):
        raise InputError(f"{path}: the mesh has non-finite vertex coordinates")
    return mesh


class MeshObjects:
    """The meshes of a normalised ``[[object]]`` spec as an object (scenes/__init__.py)."""

    def __init__(self, spec: dict):
        self.spec = spec
        self.classes = tuple(spec["classes"])
        self.meshes = []
        for o in spec["objects"]:
            mesh = load_mesh(o["mesh"]).copy()
            mesh.apply_transform(transform_matrix(o["transform"], UNITS[o["units"]]))
            self.meshes.append(mesh)
        lo = np.min([m.bounds[0] for m in self.meshes], axis=0)
        hi = np.max([m.bounds[1] for m in self.meshes], axis=0)
        self.centre = 0.5 * (lo[:2] + hi[:2])
        self.size_mm = float(max(hi[0] - lo[0], hi[1] - lo[1], 1e-3)) * 1.0001

    def _uv(self, mesh, angle_deg: float) -> np.ndarray:
        a = math.radians(angle_deg)
        xy = np.asarray(mesh.vertices)[:, :2] - self.centre
        u = xy[:, 0] * math.cos(a) + xy[:, 1] * math.sin(a)
        v = -xy[:, 0] * math.sin(a) + xy[:, 1] * math.cos(a)
        # a square of side √2·size holds the rotated object
        side = math.sqrt(2) * self.size_mm
        return np.clip(np.stack([u, v], 1) / side + 0.5, 0.0, 1.0)

    def bsdfs(self) -> list[dict]:
        out = []
        for k, o in enumerate(self.spec["objects"]):
            var = o["variation"]
            out.append(materials.bsdf(
                o["material"], albedo=o.get("albedo"),
                albedo_rel_std=var.get("albedo_rel_std"),
                alpha_log_std=var.get("alpha_log_std"), scale_mm=var.get("scale_mm", 0.3),
                size_mm=math.sqrt(2) * self.size_mm, seed=int(var.get("seed", k)),
                **o.get("part", {})))
        return out

    def mitsuba_shapes(self) -> dict:
        from .mesh import mitsuba_mesh
        return {o["name"]: mitsuba_mesh(
            o["name"], mesh.vertices, mesh.faces, bsdf,
            uv=self._uv(mesh, o["brush_direction_deg"]),
            normals=mesh.vertex_normals if o["smooth"] else None)
            for o, mesh, bsdf in zip(self.spec["objects"], self.meshes, self.bsdfs())}

    def shape_labels(self) -> dict:
        return {o["name"]: self.classes.index(o["label"]) for o in self.spec["objects"]
                if o["label"] is not None}

    def describe(self) -> dict:
        return {"kind": "meshes", "classes": list(self.classes),
                "objects": [{**o, "faces": int(len(m.faces))}
                            for o, m in zip(self.spec["objects"], self.meshes)],
                "extent_mm": self.size_mm}

    def export_meshes(self, folder) -> dict:
        from catadioptric.simulator.files.export import write_ply
        out = {}
        for o, mesh, bsdf in zip(self.spec["objects"], self.meshes, self.bsdfs()):
            path = os.path.join(folder, f"{o['name']}.ply")
            write_ply(path, mesh.vertices, mesh.faces,
                      uv=self._uv(mesh, o["brush_direction_deg"]))
            out[o["name"]] = (path, bsdf)
        return out

    def another(self, k: int = 1) -> "MeshObjects":
        """The same design with other variation seeds (another part from production) and,
        where an object's variation states it, another pose: rotated about the optical
        axis by N(0, pose_jitter_deg) [deg] and shifted across it by N(0, pose_jitter_mm)
        [mm] in x and y, and its own mean albedo and α (``part_albedo_rel_std``,
        ``part_alpha_log_std``: :func:`materials.part_scales`, recorded as ``part``; one
        draw per material and part, so that objects of one material, one batch, move
        together), drawn from its seed and k (k = 0: the object as given)."""
        objects = []
        for i, o in enumerate(self.spec["objects"]):
            seed = int(o["variation"].get("seed", i))
            var = o["variation"]
            o = {**o, "variation": {**var, "seed": seed + 1000 * k}}
            if k and (var.get("part_albedo_rel_std") or var.get("part_alpha_log_std")):
                o["part"] = materials.part_scales(var.get("part_albedo_rel_std", 0.0),
                                                  var.get("part_alpha_log_std", 0.0),
                                                  seed=0, k=k, stream=materials.stream(
                                                      o["material"]))
            if k and (o["variation"].get("pose_jitter_deg") or
                      o["variation"].get("pose_jitter_mm")):
                # the brushing turns with the part (texture coordinates are planar in x, y)
                o["transform"], turn = _jittered(o, seed, k)
                o["brush_direction_deg"] = o["brush_direction_deg"] + turn
            objects.append(o)
        return MeshObjects({**self.spec, "objects": objects})
