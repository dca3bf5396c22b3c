"""Make the suite of scenes that stress the method: ``python -m catadioptric.scenes.suite.make_suite``.

Writes the meshes (``meshes/*.ply``), the Gerber board (``gerber/*.gbr``) and the scene
files of ``scenes/suite/`` (each states what it tests). The geometry is a design choice of
this generator; every material comes from the library (:mod:`catadioptric.scenes.materials`) with its
published or stated parameters — nothing here is tuned for one method. The one number this
script *computes* is the glossy paint's albedo in ``two_paints.toml``, set so that both paints
are equally bright under the uniform pattern (so that uniform light cannot separate them by
construction): :func:`uniform_radiance`.
"""
from __future__ import annotations

import math
import os

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
MESHES = os.path.join(HERE, "meshes")
GERBER = os.path.join(HERE, "gerber")


def _ply(name, vertices, faces):
    from catadioptric.simulator.files.export import write_ply
    os.makedirs(MESHES, exist_ok=True)
    write_ply(os.path.join(MESHES, name), np.asarray(vertices, float), np.asarray(faces, int))
    return f"meshes/{name}"


def _quads(rects, z=0.0):
    """Flat axis-aligned rectangles (x0, y0, x1, y1) [mm] at height z, facing +z."""
    v, f = [], []
    for x0, y0, x1, y1 in rects:
        k = len(v)
        v += [(x0, y0, z), (x1, y0, z), (x1, y1, z), (x0, y1, z)]
        f += [(k, k + 1, k + 2), (k, k + 2, k + 3)]
    return v, f


# ---------------------------------------------------------------------------------------
# (i) two paints, equally bright under uniform light
# ---------------------------------------------------------------------------------------
def uniform_radiance(bsdf_dict: dict, *, theta_min_deg: float, n_uv: int = 64,
                     n_dir: int = 96) -> float:
    """The radiance toward the camera (+z) of a flat patch under the uniform pattern (unit
    radiance over the band θ ∈ [θ_min, 90°]): ∫_band f(ω, +z)·cos θ dω [W/(sr·m²)], by
    midpoint quadrature in (cos θ, φ) with Mitsuba's own ``eval``, averaged over an
    n_uv × n_uv grid of texture positions (the within-class variation)."""
    from catadioptric.simulator.runtime import dr, mi
    bsdf = mi.load_dict(bsdf_dict)
    z0 = math.cos(math.radians(theta_min_deg))
    zs = (np.arange(n_dir) + 0.5) / n_dir * z0  # cos θ over [0, cos θ_min]
    ps = (np.arange(2 * n_dir) + 0.5) / (2 * n_dir) * 2 * math.pi
    us = (np.arange(n_uv) + 0.5) / n_uv
    Z, P, U, V = np.meshgrid(zs, ps, us, us, indexing="ij")
    n = Z.size
    s = np.sqrt(1 - Z ** 2)
    si = dr.zeros(mi.SurfaceInteraction3f, n)
    si.n = mi.Normal3f(0, 0, 1)
    si.sh_frame = mi.Frame3f(si.n)
    si.wi = mi.Vector3f(0, 0, 1)
    si.uv = mi.Point2f(U.ravel().astype(np.float32), V.ravel().astype(np.float32))
    wo = mi.Vector3f((s * np.cos(P)).ravel().astype(np.float32),
                     (s * np.sin(P)).ravel().astype(np.float32), Z.ravel().astype(np.float32))
    val = np.array(bsdf.eval(mi.BSDFContext(), si, wo)[0], dtype=np.float64)  # f·cos θ
    dw = (z0 / n_dir) * (2 * math.pi / (2 * n_dir))
    return float(val.reshape(Z.shape).sum(axis=(0, 1)).mean() * dw)


def two_paints(theta_min_deg: float) -> str:
    from catadioptric.scenes import materials
    # a 5 × 5 checkerboard of 4 mm tiles: matte (even) and glossy (odd)
    tiles = {0: [], 1: []}
    for i in range(5):
        for j in range(5):
            x0, y0 = -10 + 4 * i, -10 + 4 * j
            tiles[(i + j) % 2].append((x0, y0, x0 + 4, y0 + 4))
    paths = {k: _ply(f"paint_{name}.ply", *_quads(tiles[k]))
             for k, name in ((0, "matte"), (1, "glossy"))}
    matte_albedo = 0.5
    var = dict(albedo_rel_std=0.15, alpha_log_std=0.3, scale_mm=0.3)
    size = math.sqrt(2) * 20.0
    r_matte = uniform_radiance(materials.bsdf("paint_matte", albedo=matte_albedo, **var,
                                              size_mm=size, seed=0),
                               theta_min_deg=theta_min_deg)
    # roughplastic (nonlinear = false) is linear in the albedo: R(a) = S + a·D
    s0 = uniform_radiance(materials.bsdf("paint_glossy", albedo=1e-6, **var, size_mm=size,
                                         seed=1), theta_min_deg=theta_min_deg)
    s1 = uniform_radiance(materials.bsdf("paint_glossy", albedo=0.5, **var, size_mm=size,
                                         seed=1), theta_min_deg=theta_min_deg)
    def glossy(a):
        return uniform_radiance(materials.bsdf("paint_glossy", albedo=a, **var, size_mm=size,
                                               seed=1), theta_min_deg=theta_min_deg)
    # nearly linear in the albedo (roughplastic with nonlinear = false; the albedo texture is
    # clipped to [0.005, 0.95]): a linear step, then secant steps
    a0, r0 = 0.5, s1
    a1 = (r_matte - s0) / ((s1 - s0) / (0.5 - 1e-6))
    r1 = glossy(a1)
    for _ in range(3):
        if abs(r1 - r_matte) < 1e-5 * r_matte:
            break
        a0, r0, a1 = a1, r1, a1 + (r_matte - r1) * (a1 - a0) / (r1 - r0)
        r1 = glossy(a1)
    glossy_albedo, r_glossy = a1, r1
    return f'''description = """
(i) Two paints that uniform light cannot tell apart: a checkerboard of 4 mm tiles of matte
paint (GGX alpha 0.26) and glossy paint (alpha 0.08), Ward 1992's latex and enamel fits
(scenes/materials.py). Equally bright by construction: the matte albedo is {matte_albedo};
the glossy albedo {glossy_albedo:.4f} was solved (scenes/suite/make_suite.py,
uniform_radiance) so that both reflect the same radiance toward the camera under the
uniform pattern over the band [{theta_min_deg:.2f}, 90] deg: {r_matte:.5f} and {r_glossy:.5f}
W/(sr m^2) per unit radiance, including the within-class variation (albedo rel. std 0.15,
alpha log-std 0.3). What separates them is where their light comes from: the glossy lobe
is narrower, so caps near the axis and near the horizon weigh the two differently. Tests:
angular patterns are necessary (uniform light is at chance).
"""

[[object]]
mesh = "{paths[0]}"
material = "paint_matte"
albedo = {matte_albedo}
variation = {{ albedo_rel_std = 0.15, alpha_log_std = 0.3, scale_mm = 0.3, seed = 0 }}
label = "matte"
name = "matte"

[[object]]
mesh = "{paths[1]}"
material = "paint_glossy"
albedo = {glossy_albedo:.6f}
variation = {{ albedo_rel_std = 0.15, alpha_log_std = 0.3, scale_mm = 0.3, seed = 1 }}
label = "glossy"
name = "glossy"
'''


# ---------------------------------------------------------------------------------------
# (ii) brushed aluminium in three directions
# ---------------------------------------------------------------------------------------
TILT_DEG = 12.0  # all three strips: the mirror direction of the camera is at 24°


def brushed() -> str:
    entries = []
    for k, angle in enumerate((0, 60, 120)):
        x0 = -9 + 6 * k
        path = _ply(f"brushed_{angle}.ply", *_quads([(x0, -9, x0 + 6, 9)]))
        entries.append(f'''[[object]]
mesh = "{path}"
material = "aluminium_brushed"
transform = {{ rotate_deg = [{TILT_DEG}, 0, 0] }}
brush_direction_deg = {angle}
variation = {{ alpha_log_std = 0.15, scale_mm = 0.3, seed = {k} }}
label = "brushed_{angle}"
name = "brushed_{angle}"
''')
    return '''description = """
(ii) Brushed aluminium in three brushing directions (0, 60 and 120 deg): three 6 x 18 mm
strips of the same material, anisotropic Beckmann alpha_u = 0.088 along the grooves and
alpha_v = 0.13 across (Ward 1992, lightly brushed aluminium; scenes/materials.py), alpha
log-std 0.15 within a strip. All three are tilted 12 deg about x, so that the camera's
mirror direction (24 deg) lies in the band: flat, such smooth metal sends the camera only
the tails of its lobe (the hole, theta < 14.8 deg, is dark). The brushing then only turns the
elongated lobe about that direction: the uniform pattern, which integrates over it, hardly
sees it; caps at different azimuths around 24 deg can. Tests: azimuthal patterns, three
classes of one material.
"""

[render]
mirror_scatters = 5  # the inner caps' light comes object -> mirror -> object and further: 4
                     # events miss up to 28 % of a cap, 5 are within noise of 8
                     # (docs/device-rung.md, "How many events")
walk_filter_px = 0   # the walk unfiltered: this part's inner caps' light is nearly all
                     # walk, and filtered it moves a cap by up to 3 % and the design's route
                     # through the device away from G.p (docs/device-rung.md, "Where the
                     # filter does not fit")

''' + "\n".join(entries)


# ---------------------------------------------------------------------------------------
# (iii) a metal part with scratches and a dent
# ---------------------------------------------------------------------------------------
SCRATCHES = [  # centre (x, y) [mm], length [mm], angle [deg]
    ((-3.0, 4.0), 10.0, 20.0), ((4.0, -2.0), 8.0, 75.0), ((-4.0, -5.0), 6.0, -35.0),
    ((5.5, 5.5), 5.0, 120.0)]
# facets tilted 10°: the camera's mirror direction (20°) lies in the band, past the hole
SCRATCH_WIDTH = 0.5  # [mm]
SCRATCH_DEPTH = 0.5 * SCRATCH_WIDTH * math.tan(math.radians(10.0))  # 44 µm
DENT = ((-5.5, 0.5), 2.0, 0.5 * 2.0 * math.tan(math.radians(10.0)))  # rim slope 2h/a: 10°


def _groove(c, length, angle, w, h):
    """A V-groove along a line: two sloped facets and two end caps."""
    a = math.radians(angle)
    d = np.array([math.cos(a), math.sin(a)])
    n = np.array([-d[1], d[0]])
    c = np.array(c)
    e0, e1 = c - 0.5 * length * d, c + 0.5 * length * d
    p = [e0 + 0.5 * w * n, e1 + 0.5 * w * n, e1 - 0.5 * w * n, e0 - 0.5 * w * n]
    v = [(*q, 0.0) for q in p] + [(*e0, -h), (*e1, -h)]
    f = [(0, 4, 5), (0, 5, 1), (3, 2, 5), (3, 5, 4), (0, 3, 4), (1, 5, 2)]
    return v, f, [tuple(q) for q in p]


def _dent(c, a, h, rings=24, segments=96):
    """A paraboloidal depression z = −h(1 − r²/a²) over the disk of radius a."""
    v, f = [(c[0], c[1], -h)], []
    for i in range(1, rings + 1):
        r = a * i / rings
        for j in range(segments):
            t = 2 * math.pi * j / segments
            v.append((c[0] + r * math.cos(t), c[1] + r * math.sin(t), -h * (1 - (r / a) ** 2)))
    for j in range(segments):
        f.append((0, 1 + j, 1 + (j + 1) % segments))
    for i in range(rings - 1):
        b0, b1 = 1 + i * segments, 1 + (i + 1) * segments
        for j in range(segments):
            j1 = (j + 1) % segments
            f += [(b0 + j, b1 + j, b1 + j1), (b0 + j, b1 + j1, b0 + j1)]
    rim = [v[1 + (rings - 1) * segments + j][:2] for j in range(segments)]
    return v, f, rim


def scratched() -> str:
    import shapely
    import trimesh
    from shapely.geometry import Polygon, box
    holes, gv, gf = [], [], []
    for c, length, angle in SCRATCHES:
        v, f, outline = _groove(c, length, angle, SCRATCH_WIDTH, SCRATCH_DEPTH)
        gf += [tuple(i + len(gv) for i in t) for t in f]
        gv += v
        holes.append(Polygon(outline))
    dv, df, rim = _dent(*DENT)
    holes.append(Polygon(rim))
    plate2d = box(-10, -10, 10, 10).difference(shapely.union_all(holes))
    plate = trimesh.creation.extrude_polygon(plate2d, 1.0)
    plate.apply_translation([0, 0, -1.0])  # top face at z = 0
    paths = {"plate": _ply("part_plate.ply", plate.vertices, plate.faces),
             "scratch": _ply("part_scratches.ply", gv, gf),
             "dent": _ply("part_dent.ply", dv, df)}
    entries = [f'''[[object]]
mesh = "{paths[k]}"
material = "stainless_steel"
variation = {{ alpha_log_std = 0.3, scale_mm = 0.3, seed = {i} }}
label = "{k}"
name = "{k}"
''' for i, k in enumerate(("plate", "scratch", "dent"))]
    return f'''description = """
(iii) A polished stainless-steel part (eta 2.04, k 3.67: Karlsson & Ribbing 1982; GGX alpha
0.05, log-std 0.3) with four scratches (V-grooves {SCRATCH_WIDTH} mm wide, {SCRATCH_DEPTH * 1000:.0f} um
deep: facets tilted 10 deg) and a dent (paraboloidal, radius {DENT[1]} mm, {DENT[2] * 1000:.0f} um deep:
slopes from 0 at its centre to 10 deg at its rim). One material, three classes that differ
only in surface orientation, two of them small (class imbalance: the defects cover a few
percent of the pixels). A flat polished surface reflects the dark hole into the camera
(dark field); tilts beyond 7.4 deg reflect the band. Tests: small defect classes, detection
by normals alone, a class (the dent) whose centre looks like the plate.
"""

''' + "\n".join(entries)


# ---------------------------------------------------------------------------------------
# (iv) the built-in PCB, (v) a board from Gerber files
# ---------------------------------------------------------------------------------------
def pcb() -> str:
    return '''description = """
(iv) The built-in synthetic PCB (scenes/pcb.py): solder mask, immersion-silver traces and
ENIG pads on a 20 mm board, 35 um copper relief, noise-modulated albedo, roughness and
micro-normals. Tests: the paper's own case; uniform light already separates much of it.
"""

[pcb]
layout_seed = 0
texture_seed = 1
'''


def gerber_board() -> str:
    """A small board with covered traces, ENIG pads and silkscreen, written as Gerber."""
    from gerbonara import MM
    from gerbonara.apertures import CircleAperture
    from gerbonara.graphic_objects import Flash, Line, Region

    from catadioptric.scenes.gerber import write_layers

    def rect(x0, y0, x1, y1):
        return Region([(x0, y0), (x1, y0), (x1, y1), (x0, y1)], unit=MM)

    rng = np.random.default_rng(7)
    pads, discs, traces, silk = [], [], [], []
    for cx, cy, n, vertical in ((-5.0, 4.0, 6, False), (4.0, 5.0, 4, True),
                                (2.0, -5.0, 8, False)):
        body = 3.0
        for side in (-1, 1):
            for k in range(n):
                off = (k - (n - 1) / 2) * 1.27
                if vertical:
                    x, y = cx + side * (body / 2 + 0.6), cy + off
                    pads.append((x - 0.6, y - 0.35, x + 0.6, y + 0.35))
                else:
                    x, y = cx + off, cy + side * (body / 2 + 0.6)
                    pads.append((x - 0.35, y - 0.6, x + 0.35, y + 0.6))
        hw = (n * 1.27) / 2 + 0.5
        bx, by = (body / 2 - 0.3, hw) if vertical else (hw, body / 2 - 0.3)
        lw = 0.4  # silkscreen line width [mm] (inside the pad rows, over mask)
        for x0, y0, x1, y1 in ((cx - bx, cy - by, cx + bx, cy - by + lw),
                               (cx - bx, cy + by - lw, cx + bx, cy + by),
                               (cx - bx, cy - by, cx - bx + lw, cy + by),
                               (cx + bx - lw, cy - by, cx + bx, cy + by)):
            silk.append((x0, y0, x1, y1))
    # marking blocks (reference designators, logos) printed on the mask
    for x, y in ((-7.0, -1.0), (7.0, 1.0), (-1.0, 8.2), (6.5, -8.0)):
        silk.append((x - 0.9, y - 0.5, x + 0.9, y + 0.5))
    for _ in range(10):
        discs.append((*rng.uniform(-8.5, 8.5, 2), float(rng.uniform(0.35, 0.6))))
    for _ in range(24):
        x, y = rng.uniform(-8.5, 8.5, 2)
        w = float(rng.uniform(0.25, 0.5))
        for _seg in range(2):
            L = float(rng.uniform(2, 6)) * rng.choice([-1, 1])
            if rng.random() < 0.5:
                nx, ny = float(np.clip(x + L, -9.3, 9.3)), y
            else:
                nx, ny = x, float(np.clip(y + L, -9.3, 9.3))
            traces.append((min(x, nx) - w / 2, min(y, ny) - w / 2, max(x, nx) + w / 2,
                           max(y, ny) + w / 2))
            x, y = nx, ny
    flashes = [Flash(x, y, CircleAperture(2 * r, unit=MM), unit=MM) for x, y, r in discs]
    half = 10.0
    ap = CircleAperture(0.05, unit=MM)
    corners = [(-half, -half), (half, -half), (half, half), (-half, half), (-half, -half)]
    layers = {"copper": [rect(*t) for t in traces] + [rect(*p) for p in pads] + flashes,
              "mask": [rect(*p) for p in pads] + [Flash(x, y, CircleAperture(2 * r, unit=MM),
                                                        unit=MM) for x, y, r in discs],
              "finish": [rect(*p) for p in pads] + [Flash(x, y, CircleAperture(2 * r, unit=MM),
                                                          unit=MM) for x, y, r in discs],
              "silkscreen": [rect(*s) for s in silk],
              "outline": [Line(*a, *b, ap, unit=MM) for a, b in zip(corners, corners[1:])]}
    write_layers(GERBER, layers, lambda layer: f"board-{layer}.gbr")
    names = {layer: f"gerber/board-{layer}.gbr" for layer in layers}
    return f'''description = """
(v) A board from Gerber files (scenes/suite/gerber/, written by make_suite.py with
gerbonara): copper traces under green solder mask, ENIG pads and vias in mask openings, white
silkscreen outlines. Classes: mask (over laminate and over traces: one class, with the
traces' 35 um relief under it), ENIG, silkscreen. Tests: the Gerber path, three classes with
a thin printed one.
"""

[gerber]
copper = "{names['copper']}"
mask = "{names['mask']}"
finish = "{names['finish']}"
silkscreen = "{names['silkscreen']}"
outline = "{names['outline']}"

[gerber.materials]
silkscreen = {{ type = "roughplastic", distribution = "ggx", alpha = 0.26, int_ior = 1.5, diffuse_reflectance = 0.8 }}

[gerber.labels]
mask = "mask"
finish = "enig"
silkscreen = "silkscreen"
laminate = ""
copper = ""
'''


CALIBRATION = os.path.join(os.path.dirname(HERE), "calibration")


def calibration_target() -> str:
    """The calibration target of ``catadioptric calibrate`` (scenes/calibration/): a matte
    white plate (x in [-7, 0], y in [-5, 5] mm) beside a glazed ceramic one (x in [0, 7])
    tilted 12 deg about x, so that its gloss sees the lit band (the mirror direction of the
    camera's, 24 deg) and the caps' edges; both edges in x and y lie in the field, so that
    an offset moves them in the image. Variation off: a target is one object, measured."""
    from catadioptric.simulator.files.export import write_ply
    os.makedirs(CALIBRATION, exist_ok=True)
    for name, rect in (("white", (-7.0, -5.0, 0.0, 5.0)), ("ceramic", (0.0, -5.0, 7.0, 5.0))):
        v, f = _quads([rect])
        write_ply(os.path.join(CALIBRATION, f"{name}.ply"), np.asarray(v, float),
                  np.asarray(f, int))
    return '''description = """
The calibration target of catadioptric calibrate: a matte white plate (albedo 0.8) beside a
glazed ceramic one tilted 12 deg about x, each 7 x 10 mm; no variation. Captured under the
basis and fitted, it gives the device as built (docs/device.md).
"""

[camera]
resolution = 32

[projector]
gamma = 2.2

[[object]]
mesh = "white.ply"
material = "paint_matte"
albedo = 0.8
variation = { albedo_rel_std = 0.0, alpha_log_std = 0.0 }
label = "white"
name = "white"

[[object]]
mesh = "ceramic.ply"
material = "ceramic"
transform = { rotate_deg = [12.0, 0, 0] }
variation = { albedo_rel_std = 0.0, alpha_log_std = 0.0 }
label = "ceramic"
name = "ceramic"
'''


def main():
    from catadioptric.simulator.optics.geometry import DeviceGeometry
    theta_min = DeviceGeometry().theta_min_deg
    files = {"two_paints.toml": two_paints(theta_min), "brushed_aluminium.toml": brushed(),
             "scratched_part.toml": scratched(), "pcb.toml": pcb(),
             "gerber_board.toml": gerber_board()}
    for name, text in files.items():
        with open(os.path.join(HERE, name), "w", encoding="utf-8") as f:
            f.write(f"# written by scenes/suite/make_suite.py\n{text}")
        print("wrote", os.path.join(HERE, name))
    path = os.path.join(CALIBRATION, "target.toml")
    with open(path, "w", encoding="utf-8") as f:
        f.write(f"# written by scenes/suite/make_suite.py\n{calibration_target()}")
    print("wrote", path)


if __name__ == "__main__":
    main()
