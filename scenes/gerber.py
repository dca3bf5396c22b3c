"""Boards from Gerber (RS-274X) layers, read with gerbonara; and the built-in board written out
as Gerber.

Library choice: ``gerbonara`` (Apache-2.0) reads *and writes* Gerber with an object model and
unit handling; ``pygerber`` 2.x only parses and renders rasters/SVG (no polygons, no writer),
and its 3.x line with a builder and shapely output is an alpha without a release since 2024.
On Python 3.11 pip installs gerbonara 1.5.0 (1.6 needs 3.12); two of its quirks are handled
here: it writes ``G75`` without the closing ``*`` (patched in the text after writing), and it
rounds aperture sizes to 4 significant digits (rectangles are therefore written as exact
regions; circles as flashes, ≤ 0.5 µm off).

A scene file's ``[gerber]`` table::

    [gerber]
    copper = "board-F.Cu.gbr"        # required; paths relative to the scene file
    mask = "board-F.Mask.gbr"        # openings in the solder mask (optional: no mask)
    silkscreen = "board-F.SilkS.gbr" # optional
    finish = "board-F.Finish.gbr"    # optional: exposed copper that gets the finish
    outline = "board-Edge.Cuts.gbr"  # optional; else the bounding box of all layers + margin
    board_thickness_mm = 1.6
    copper_um = 35.0
    mask_um = 20.0
    finish_um = 5.0
    silkscreen_um = 15.0
    centre = true                    # move the board centre to F
    [gerber.materials]               # library names (catadioptric.scenes.materials) or BSDF tables
    mask = "solder_mask_green"; laminate = "fr4"; copper = "immersion_silver"
    finish = "enig_gold"; silkscreen = "paint_matte"
    [gerber.labels]                  # region → class name ("" = background)
    mask = "substrate"; copper = "silver"; finish = "gold"; silkscreen = "silkscreen"
    laminate = "laminate"
    [gerber.variation]               # as [[object]] variation
    albedo_rel_std = 0.15; alpha_log_std = 0.3; scale_mm = 0.3; seed = 0
    part_albedo_rel_std = 0.1; part_alpha_log_std = 0.2  # from board to board (per material;
                                                          # conductors have no albedo to spread)

Regions (2-D, shapely): board B, copper C, mask openings O, finish layer Φ, silkscreen S.
Exposed copper E = C ∩ O (C without a mask layer), finish F = E ∩ Φ (none without a finish
layer), mask M = B − O, bare laminate L = (B ∩ O) − C. Each is extruded (trimesh) to its
height: laminate top at z = 0 (the focus F), copper to ``copper_um``, finish
``finish_um`` higher, mask ``mask_um`` over laminate and over covered copper, silkscreen
``silkscreen_um`` over the mask.
"""
from __future__ import annotations

import os
import warnings

import numpy as np

from catadioptric.simulator import checks as ck
from catadioptric.simulator.errors import InputError

from . import materials
from .objects import VARIATION_CHECKS

LAYERS = ("copper", "mask", "silkscreen", "finish", "outline")
REGIONS = ("laminate", "mask", "copper", "finish", "silkscreen")
DEFAULT_MATERIALS = {"laminate": "fr4", "mask": "solder_mask_green",
                     "copper": "immersion_silver", "finish": "enig_gold",
                     "silkscreen": "paint_matte"}
DEFAULT_LABELS = {"laminate": "laminate", "mask": "substrate", "copper": "silver",
                  "finish": "gold", "silkscreen": "silkscreen"}
NUMBERS = {"board_thickness_mm": 1.6, "copper_um": 35.0, "mask_um": 20.0, "finish_um": 5.0,
           "silkscreen_um": 15.0, "margin_mm": 0.5}
KEYS = set(LAYERS) | set(NUMBERS) | {"centre", "materials", "labels", "variation"}
#: layer thicknesses [mm, µm as named] and the margin [mm]: finite, ≥ 0, at most 10 mm
NUMBER_CHECKS = {**{k: ck.num(0, 1e4 if k.endswith("_um") else 10) for k in NUMBERS},
                 "centre": ck.boolean()}


def normalise(spec, *, base: str) -> dict:
    """Validate a ``[gerber]`` table; paths made absolute."""
    if not isinstance(spec, dict):
        raise InputError("[gerber] must be a table")
    unknown = set(spec) - KEYS
    if unknown:
        raise InputError(f"[gerber]: unknown key(s) {sorted(unknown)}; expected {sorted(KEYS)}")
    if "copper" not in spec:
        raise InputError("[gerber] needs copper = \"<copper layer file>\"")
    out = {"kind": "gerber", "files": {}}
    for layer in LAYERS:
        if layer in spec:
            p = spec[layer]
            if not isinstance(p, str):
                raise InputError(f"[gerber] {layer} must be a file name")
            p = p if os.path.isabs(p) else os.path.join(base, p)
            if not os.path.isfile(p):
                raise InputError(f"[gerber] {layer}: file not found: {p}")
            out["files"][layer] = os.path.abspath(p)
    ck.check_fields(spec, NUMBER_CHECKS, "[gerber]")
    for k, default in NUMBERS.items():
        out[k] = float(spec.get(k, default))
    out["centre"] = bool(spec.get("centre", True))
    for name in ("materials", "labels", "variation"):
        if not isinstance(spec.get(name, {}), dict):
            raise InputError(f"[gerber.{name}] must be a table")
    mats = {**DEFAULT_MATERIALS, **spec.get("materials", {})}
    labels = {**DEFAULT_LABELS, **spec.get("labels", {})}
    for name, table, valid in (("materials", mats, None), ("labels", labels, None)):
        extra = set(table) - set(REGIONS)
        if extra:
            raise InputError(f"[gerber.{name}]: unknown region(s) {sorted(extra)}; regions "
                             f"are {list(REGIONS)}")
    for region, m in mats.items():
        try:
            materials.lookup(m)
        except ValueError as e:
            raise InputError(f"[gerber.materials] {region}: {e}") from None
    for region, lab in labels.items():
        if not (isinstance(lab, str) and len(lab) <= 200):
            raise InputError(f"[gerber.labels] {region} must be a class name (or \"\")")
    var = spec.get("variation", {})
    if set(var) - set(VARIATION_CHECKS):
        raise InputError(f"[gerber.variation] takes {', '.join(VARIATION_CHECKS)}")
    ck.check_fields(var, VARIATION_CHECKS, "[gerber.variation]")
    out.update(materials=mats, labels=labels, variation=dict(var))
    present = present_regions(out)
    classes = []
    for region in REGIONS:
        lab = labels[region]
        if region in present and lab and lab not in classes:
            classes.append(lab)
    if len(classes) < 2:
        raise InputError(f"[gerber]: {len(classes)} labelled class(es) among the regions the "
                         "layers define; at least two are needed")
    out["classes"] = classes
    return out


def present_regions(spec) -> list[str]:
    """The regions the given layers can produce."""
    f = spec["files"]
    out = ["copper"]
    if "mask" in f:
        out += ["mask", "laminate"]
    else:
        out += ["laminate"]
    if "finish" in f:
        out.append("finish")
    if "silkscreen" in f:
        out.append("silkscreen")
    return [r for r in REGIONS if r in out]


# ---------------------------------------------------------------------------------------
# reading: Gerber → shapely
# ---------------------------------------------------------------------------------------
def _prim_to_shape(p, tol=0.002):
    from gerbonara import graphic_primitives as gp
    from gerbonara.utils import approximate_arc
    from shapely import affinity, make_valid
    from shapely.geometry import LineString, Point, Polygon, box
    if isinstance(p, gp.Circle):
        return Point(p.x, p.y).buffer(p.r, quad_segs=32)
    if isinstance(p, gp.Rectangle):
        r = box(p.x - p.w / 2, p.y - p.h / 2, p.x + p.w / 2, p.y + p.h / 2)
        return affinity.rotate(r, p.rotation, origin=(p.x, p.y), use_radians=True)
    if isinstance(p, gp.Line):  # a round-capped stroke
        if not p.width:
            return Polygon()
        return LineString([(p.x1, p.y1), (p.x2, p.y2)]).buffer(p.width / 2, quad_segs=32)
    if isinstance(p, gp.Arc):  # centre absolute here
        if not p.width:
            return Polygon()
        pts = list(approximate_arc(p.cx, p.cy, p.x1, p.y1, p.x2, p.y2, p.clockwise,
                                   max_error=tol))
        return LineString(pts).buffer(p.width / 2, quad_segs=32)
    if isinstance(p, gp.ArcPoly):  # regions (arcs included), macro outlines, polygons
        pts = []
        for p1, p2, (cw, c) in p.segments:
            pts += [p1] if cw is None else list(approximate_arc(*c, *p1, *p2, cw,
                                                                max_error=tol))[:-1]
        return make_valid(Polygon(pts)) if len(pts) >= 3 else Polygon()
    raise InputError(f"unsupported Gerber primitive {type(p).__name__}")


def read_layer(path: str):
    """A Gerber layer as one shapely geometry [mm]: dark objects united, clear ones (LPC,
    aperture holes) subtracted, in file order."""
    import shapely
    from gerbonara import MM, GerberFile
    from shapely.geometry import Polygon
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # gerbonara warns about harmless dialects
            gf = GerberFile.open(path)
    except Exception as e:  # the parser raises many types for broken files
        raise InputError(f"{path}: cannot read as Gerber ({type(e).__name__}: {e})") from None
    acc, batch = Polygon(), []
    for obj in gf.objects:
        for prim in obj.to_primitives(MM):
            s = _prim_to_shape(prim)
            if prim.polarity_dark:
                batch.append(s)
            else:
                acc = shapely.union_all([acc, *batch]).difference(s)
                batch = []
    geom = shapely.union_all([acc, *batch])
    return shapely.make_valid(geom)


def _polygons(geom):
    from shapely.geometry import MultiPolygon, Polygon
    if geom.is_empty:
        return []
    if isinstance(geom, Polygon):
        return [geom]
    if isinstance(geom, MultiPolygon):
        return list(geom.geoms)
    return [g for part in getattr(geom, "geoms", []) for g in _polygons(part)]


def _extrude(geom, z0: float, height: float):
    import trimesh
    meshes = []
    for poly in _polygons(geom):
        if poly.area <= 1e-9 or height <= 0:
            continue
        m = trimesh.creation.extrude_polygon(poly, height)
        m.apply_translation([0.0, 0.0, z0])
        meshes.append(m)
    return trimesh.util.concatenate(meshes) if meshes else None


class GerberBoard:
    """A board from Gerber layers as an object (scenes/__init__.py)."""

    def __init__(self, spec: dict):
        import shapely
        from shapely import affinity
        from shapely.geometry import box
        self.spec = spec
        self.classes = tuple(spec["classes"])
        f = spec["files"]
        layers = {k: read_layer(p) for k, p in f.items()}
        copper = layers["copper"]
        if copper.is_empty:
            raise InputError(f"{f['copper']}: the copper layer holds no shapes (not a "
                             "Gerber file, or an empty one)")
        if "outline" in layers and not layers["outline"].is_empty:
            # the board edge is the centre line of the outline's strokes: the outer boundary
            # of the largest stroked ring, moved in by half the stroke width (≈ area / length)
            ring = max(_polygons(layers["outline"].buffer(0)), key=lambda p: p.area)
            outer = shapely.geometry.Polygon(ring.exterior)
            length = 0.5 * (ring.exterior.length + sum(i.length for i in ring.interiors))
            width = ring.area / length if ring.interiors and length > 0 else 0.0
            board = shapely.make_valid(outer.buffer(-0.5 * width, join_style="mitre"))
        else:
            bounds = np.array([g.bounds for g in layers.values() if not g.is_empty])
            lo, hi = bounds[:, :2].min(0), bounds[:, 2:].max(0)
            mg = spec["margin_mm"]
            board = box(lo[0] - mg, lo[1] - mg, hi[0] + mg, hi[1] + mg)
        dx = dy = 0.0
        if spec["centre"]:
            c = board.centroid
            dx, dy = -c.x, -c.y
        move = (lambda g: affinity.translate(g, dx, dy))
        board, layers = move(board), {k: move(g) for k, g in layers.items()}
        self.board = board
        copper = layers["copper"].intersection(board)
        opening = layers["mask"].intersection(board) if "mask" in layers else board
        exposed = copper.intersection(opening)
        fin = layers.get("finish")
        finish = exposed.intersection(fin) if fin is not None else shapely.geometry.Polygon()
        regions = {
            "copper": exposed.difference(finish),
            "finish": finish,
            "laminate": opening.difference(copper),
        }
        if "mask" in layers:
            regions["mask"] = board.difference(opening)
            covered = copper.difference(opening)
        else:
            covered = shapely.geometry.Polygon()
        top_mask = regions.get("mask", shapely.geometry.Polygon())
        silk = shapely.geometry.Polygon()
        if "silkscreen" in layers:
            silk = layers["silkscreen"].intersection(top_mask if "mask" in layers
                                                     else board.difference(copper))
            regions["silkscreen"] = silk
        self.regions = {**regions, **({"mask": top_mask.difference(silk)}
                                      if "mask" in regions else {})}
        self.covered_copper = covered
        mm = 1e-3
        cu, msk = spec["copper_um"] * mm, spec["mask_um"] * mm
        z = {"copper": (0.0, cu), "finish": (0.0, cu + spec["finish_um"] * mm),
             "mask": (0.0, msk)}
        self.meshes = {}
        import trimesh
        t = spec["board_thickness_mm"]
        slab = _extrude(board, -t, t) if t > 0 else None
        if slab is not None:
            self.meshes["laminate"] = slab
        for region in ("copper", "finish"):
            m = _extrude(regions[region], *z[region])
            if m is not None:
                self.meshes[region] = m
        if not silk.is_empty:
            # the ink lies on the mask: over laminate at the mask's height, over covered
            # copper on the mask over it (never inside another surface: no coincident faces)
            h = spec["silkscreen_um"] * mm
            base = msk if "mask" in regions else 0.0
            parts = [m for m in (_extrude(silk.difference(covered), base, h),
                                 _extrude(silk.intersection(covered), cu + base, h))
                     if m is not None]
            if parts:
                self.meshes["silkscreen"] = trimesh.util.concatenate(parts)
        if "mask" in regions:
            parts = [m for m in (
                _extrude(regions["mask"].difference(covered), *z["mask"]),
                _extrude(regions["mask"].intersection(covered), cu, msk),
                _extrude(covered, 0.0, cu)) if m is not None]
            if parts:
                self.meshes["mask"] = trimesh.util.concatenate(parts)
        lo, hi = np.array(board.bounds[:2]), np.array(board.bounds[2:])
        self.centre, self.size_mm = 0.5 * (lo + hi), float(max(hi - lo)) * 1.0001

    def _uv(self, mesh):
        xy = (np.asarray(mesh.vertices)[:, :2] - self.centre) / self.size_mm + 0.5
        return np.clip(xy, 0.0, 1.0)

    def bsdfs(self) -> dict:
        var = self.spec["variation"]
        out = {}
        for k, region in enumerate(self.meshes):
            out[region] = materials.bsdf(
                self.spec["materials"][region], albedo_rel_std=var.get("albedo_rel_std"),
                alpha_log_std=var.get("alpha_log_std"), scale_mm=var.get("scale_mm", 0.3),
                size_mm=self.size_mm, seed=int(var.get("seed", 0)) * 101 + k,
                **self.spec.get("part", {}).get(region, {}))
        return out

    def mitsuba_shapes(self) -> dict:
        from .mesh import mitsuba_mesh
        bsdfs = self.bsdfs()
        return {f"gerber_{r}": mitsuba_mesh(f"gerber_{r}", m.vertices, m.faces, bsdfs[r],
                                            uv=self._uv(m))
                for r, m in self.meshes.items()}

    def shape_labels(self) -> dict:
        labels = self.spec["labels"]
        return {f"gerber_{r}": self.classes.index(labels[r]) for r in self.meshes
                if labels.get(r)}

    def describe(self) -> dict:
        return {"kind": "gerber", "classes": list(self.classes),
                "files": self.spec["files"], "regions_mm2": {
                    r: round(float(g.area), 4) for r, g in self.regions.items()},
                "board_mm": [round(float(v), 4) for v in self.board.bounds],
                **{k: self.spec[k] for k in NUMBERS}, "materials": self.spec["materials"],
                "labels": self.spec["labels"], "variation": self.spec["variation"],
                **({"part": self.spec["part"]} if "part" in self.spec else {})}

    def export_meshes(self, folder) -> dict:
        from catadioptric.simulator.files.export import write_ply
        out = {}
        bsdfs = self.bsdfs()
        for region, mesh in self.meshes.items():
            path = os.path.join(folder, f"gerber_{region}.ply")
            write_ply(path, mesh.vertices, mesh.faces, uv=self._uv(mesh))
            out[f"gerber_{region}"] = (path, bsdfs[region])
        return out

    def another(self, k: int = 1) -> "GerberBoard":
        """The same board with other texture seeds (another board from production) and,
        where the variation states a spread from board to board, each material's own mean
        albedo and α (:func:`materials.part_scales`, one draw per material, recorded as
        ``part``)."""
        var = {**self.spec["variation"], "seed": int(self.spec["variation"].get("seed", 0))
               + 1000 * k}
        spec = {**self.spec, "variation": var}
        r, s = (float(self.spec["variation"].get(f"part_{n}", 0.0))
                for n in ("albedo_rel_std", "alpha_log_std"))
        if k and (r or s):
            spec["part"] = {region: materials.part_scales(
                r, s, seed=0, k=k, stream=materials.stream(self.spec["materials"][region]))
                for region in self.meshes}
        return GerberBoard(spec)


# ---------------------------------------------------------------------------------------
# writing: the built-in board as Gerber
# ---------------------------------------------------------------------------------------
def _fix_gerbonara_output(path: str) -> None:
    """gerbonara 1.5 writes ``G75`` and ``G01**`` (other parsers reject both)."""
    with open(path) as f:
        text = f.read()
    text = text.replace("\nG75\n", "\nG75*\n").replace("G01**", "G01*")
    from catadioptric.simulator.files.io import atomic_path
    with atomic_path(path, suffix=".gbr") as tmp:
        with open(tmp, "w") as f:
            f.write(text)


def write_pcb(pcb, folder: str, *, name: str = "pcb") -> dict:
    """The built-in board (:class:`catadioptric.scenes.pcb.PCB`) as Gerber layers in ``folder``: copper
    (traces and pads, as regions; vias as circle flashes), mask openings (all copper is
    exposed on the built-in board), finish (the ENIG pads), outline. Returns
    {layer: path}; ``scene_table(paths)`` is the matching ``[gerber]`` table."""
    from gerbonara import MM
    from gerbonara.apertures import CircleAperture
    from gerbonara.graphic_objects import Flash, Line, Region

    def rect(x0, y0, x1, y1):
        return Region([(x0, y0), (x1, y0), (x1, y1), (x0, y1)], unit=MM)

    def disc(cx, cy, r):
        return Flash(cx, cy, CircleAperture(2 * r, unit=MM), unit=MM)

    lay = pcb.layout
    gold = [rect(*r) for r in lay.gold_rects] + [disc(*d) for d in lay.gold_disks]
    copper = [rect(*r) for r in lay.silver_rects] + gold
    half = 0.5 * pcb.params.size_mm
    ap = CircleAperture(0.05, unit=MM)
    corners = [(-half, -half), (half, -half), (half, half), (-half, half), (-half, -half)]
    outline = [Line(*a, *b, ap, unit=MM) for a, b in zip(corners, corners[1:])]
    files = {"copper": copper, "mask": [rect(*r) for r in lay.silver_rects] + [
        rect(*r) for r in lay.gold_rects] + [disc(*d) for d in lay.gold_disks],
             "finish": gold, "outline": outline}
    suffix = {"copper": "F_Cu", "mask": "F_Mask", "finish": "F_Finish", "outline": "Edge_Cuts"}
    return write_layers(folder, files, lambda layer: f"{name}-{suffix[layer]}.gbr")


def write_layers(folder: str, layers: dict, filename) -> dict:
    """Write each layer's gerbonara objects to ``folder/filename(layer)``; returns
    {layer: path}."""
    from gerbonara import GerberFile
    os.makedirs(folder, exist_ok=True)
    paths = {}
    for layer, objs in layers.items():
        g = GerberFile()
        g.objects += objs
        path = os.path.join(folder, filename(layer))
        g.save(path)
        _fix_gerbonara_output(path)
        paths[layer] = path
    return paths


def scene_table(paths: dict, pcb=None) -> dict:
    """The ``[gerber]`` table for :func:`write_pcb`'s files, with the built-in board's
    materials and classes (substrate, silver, gold)."""
    t = {k: v for k, v in paths.items()}
    t["labels"] = {"mask": "substrate", "copper": "silver", "finish": "gold",
                   "laminate": "substrate", "silkscreen": ""}
    if pcb is not None:
        t["copper_um"] = float(pcb.params.copper_um)
        t["finish_um"] = float(pcb.params.enig_um)
        t["board_thickness_mm"] = float(pcb.params.thickness_mm)
    return t
