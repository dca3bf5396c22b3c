"""A synthetic printed circuit board (PCB) with three materials, built with trimesh.

Geometry (lengths in [mm]): a square FR-4 board ``size_mm`` across and 1.6 mm thick, top
face at z = 0 (the mirror focus F), covered by solder mask; silver traces (copper relief
``copper_um`` = 35 µm, 1 oz copper, with an immersion-silver finish) and gold pads (ENIG:
copper plus ≈ 5 µm Ni/Au, so pads stand ``copper_um + enig_um`` high and lie on top of traces
they touch). The layout — IC footprints with rows of rectangular SMD pads, round through-hole
and via pads, Manhattan traces — comes from ``layout_seed``.

Materials (grayscale, Mitsuba mono):
- substrate: solder mask as a rough dielectric coating over a diffuse base (``roughplastic``,
  GGX, n = 1.5 for the epoxy-acrylate mask). Base albedo 0.12 (dark green mask seen in gray).
  Roughness varies between α = 0.08 and 0.25 (``blendbsdf`` weighted by a noise texture),
  albedo by a noise texture (relative std ``albedo_rel_std``).
- silver: ``roughconductor`` with Mitsuba's ``Ag`` preset, GGX, α = 0.10 (immersion silver
  is bright and fairly smooth), α modulated by noise (log-normal, ``alpha_log_std``).
- gold: ``roughconductor`` with the ``Au`` preset, GGX, α = 0.20 (ENIG is satin: its nickel
  underlayer is micro-rough), modulated likewise.
All three carry a micro-normal perturbation (``normalmap`` from a random height field,
RMS tilt ``normal_tilt_deg``), so the within-class scatter holds physical variation, not only
Monte Carlo noise. The values are plausible mid-range choices for these finishes, fixed
before any classification was run; they are not tuned to make a method win.

Ground truth: :meth:`PCB.material_at` gives the top-most material at board points
(gold > silver > substrate), from the layout itself — exact, unlike render-based ids.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from catadioptric.simulator import checks as ck
from catadioptric.simulator.checks import check_fields
from catadioptric.simulator.errors import InputError

from .noise import gaussian_field

LABELS = ("substrate", "silver", "gold")
SUBSTRATE, SILVER, GOLD = 0, 1, 2
MIXED = -1  # a pixel that straddles two materials (left out of scoring)


#: Every PCB parameter's type and range (lengths [mm] unless noted; seeds: integers in
#: [0, 2⁶³)). The ranges are generous but finite: what the generator can build in memory.
PCB_CHECKS = {
    "size_mm": ck.num(4, 40), "thickness_mm": ck.num(0, 10, open_lo=True),
    "copper_um": ck.num(0, 500, open_lo=True), "enig_um": ck.num(0, 100),
    "layout_seed": ck.seed(), "texture_seed": ck.seed(),
    "n_ics": ck.int_in(0, 50), "n_traces": ck.int_in(0, 2000), "n_vias": ck.int_in(0, 2000),
    "trace_width_mm": ck.num_pair(0, 5, open_lo=True),
    "substrate_albedo": ck.num(0, 1, open_lo=True, open_hi=True),
    "substrate_ior": ck.num(1, 3), "substrate_alpha": ck.num_pair(0, 1, open_lo=True),
    "silver_alpha": ck.num(0, 1, open_lo=True), "gold_alpha": ck.num(0, 1, open_lo=True),
    "albedo_rel_std": ck.num(0, 1), "alpha_log_std": ck.num(0, 3),
    "normal_tilt_deg": ck.num(0, 45), "noise_scale_mm": ck.num(0, 20, open_lo=True),
    "texture_res": ck.int_in(16, 8192),
    "part_albedo_rel_std": ck.num(0, 0.5), "part_alpha_log_std": ck.num(0, 1),
}


@dataclasses.dataclass(frozen=True)
class PCBParams:
    """Parameters of the synthetic PCB. Lengths in [mm] unless noted."""

    size_mm: float = 20.0
    thickness_mm: float = 1.6
    copper_um: float = 35.0
    enig_um: float = 5.0
    layout_seed: int = 0
    texture_seed: int = 1
    n_ics: int = 3
    n_traces: int = 28
    n_vias: int = 14
    trace_width_mm: tuple[float, float] = (0.25, 0.6)
    # materials
    substrate_albedo: float = 0.12
    substrate_ior: float = 1.5
    substrate_alpha: tuple[float, float] = (0.08, 0.25)
    silver_alpha: float = 0.10
    gold_alpha: float = 0.20
    albedo_rel_std: float = 0.15
    alpha_log_std: float = 0.3
    normal_tilt_deg: float = 2.0
    noise_scale_mm: float = 0.3
    texture_res: int = 512
    # from board to board (:meth:`PCB.another`): the mask's mean albedo, each finish's α
    part_albedo_rel_std: float = 0.0
    part_alpha_log_std: float = 0.0

    def __post_init__(self):
        check_fields(dataclasses.asdict(self), PCB_CHECKS, "[pcb]")

    def to_dict(self):
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "PCBParams":
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise InputError(f"unknown PCB parameter(s): {sorted(unknown)}; "
                             f"expected some of {sorted(names)}")
        d = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}
        return cls(**d)


@dataclasses.dataclass
class Layout:
    """2-D features of the board: axis-aligned rectangles (x0, y0, x1, y1) and disks
    (cx, cy, r), per material."""

    silver_rects: list = dataclasses.field(default_factory=list)
    gold_rects: list = dataclasses.field(default_factory=list)
    gold_disks: list = dataclasses.field(default_factory=list)


def _make_layout(p: PCBParams) -> Layout:
    rng = np.random.default_rng(p.layout_seed)
    half = 0.5 * p.size_mm
    margin = 0.8
    lay = Layout()
    anchors = []  # pad centres that traces connect
    # IC footprints: two rows of SMD pads
    for _ in range(p.n_ics):
        n_pads = int(rng.integers(4, 9))
        pitch = float(rng.choice([0.65, 0.8, 1.0, 1.27]))
        pw, ph = 0.55 * pitch, float(rng.uniform(0.9, 1.5))
        body = float(rng.uniform(2.5, 4.5))
        wid = (n_pads - 1) * pitch + pw
        cx = float(rng.uniform(-half + margin + wid / 2, half - margin - wid / 2))
        cy = float(rng.uniform(-half + margin + body / 2 + ph, half - margin - body / 2 - ph))
        vertical = bool(rng.integers(0, 2))
        for row in (-1, 1):
            for k in range(n_pads):
                x = cx - wid / 2 + pw / 2 + k * pitch
                y = cy + row * (body / 2 + ph / 2)
                r = (x - pw / 2, y - ph / 2, x + pw / 2, y + ph / 2)
                if vertical:  # rotate the footprint by 90° about its centre
                    r = (cx - (r[3] - cy), cy + (r[0] - cx), cx - (r[1] - cy), cy + (r[2] - cx))
                    r = (min(r[0], r[2]), min(r[1], r[3]), max(r[0], r[2]), max(r[1], r[3]))
                lay.gold_rects.append(r)
                anchors.append((0.5 * (r[0] + r[2]), 0.5 * (r[1] + r[3])))
    # through-hole / via pads
    for _ in range(p.n_vias):
        r = float(rng.uniform(0.3, 0.7))
        c = rng.uniform(-half + margin, half - margin, size=2)
        lay.gold_disks.append((float(c[0]), float(c[1]), r))
        anchors.append((float(c[0]), float(c[1])))
    # Manhattan traces: from a pad (or a random point) with 1-3 axis-aligned segments
    lo, hi = -half + 0.3, half - 0.3
    for _ in range(p.n_traces):
        w = float(rng.uniform(*p.trace_width_mm))
        if anchors and rng.random() < 0.8:
            x, y = anchors[int(rng.integers(len(anchors)))]
        else:
            x, y = (float(v) for v in rng.uniform(lo, hi, size=2))
        for _seg in range(int(rng.integers(1, 4))):
            length = float(rng.uniform(1.0, 7.0)) * rng.choice([-1, 1])
            if rng.random() < 0.5:
                nx, ny = float(np.clip(x + length, lo, hi)), y
            else:
                nx, ny = x, float(np.clip(y + length, lo, hi))
            lay.silver_rects.append((min(x, nx) - w / 2, min(y, ny) - w / 2,
                                     max(x, nx) + w / 2, max(y, ny) + w / 2))
            x, y = nx, ny
    return lay


class PCB:
    """The synthetic PCB: layout, trimesh meshes, Mitsuba shapes and ground truth."""

    def __init__(self, params: PCBParams | None = None):
        self.params = params or PCBParams()
        self.layout = _make_layout(self.params)
        rng = np.random.default_rng(self.params.texture_seed)
        p = self.params
        self.textures = {
            "albedo": gaussian_field(p.texture_res, p.size_mm, p.noise_scale_mm, rng),
            "substrate_rough": gaussian_field(p.texture_res, p.size_mm, p.noise_scale_mm, rng),
            "silver_rough": gaussian_field(p.texture_res, p.size_mm, p.noise_scale_mm, rng),
            "gold_rough": gaussian_field(p.texture_res, p.size_mm, p.noise_scale_mm, rng),
            "height": gaussian_field(p.texture_res, p.size_mm, 0.5 * p.noise_scale_mm, rng),
        }

    # -- geometry ------------------------------------------------------------------------
    def meshes(self) -> dict:
        """One trimesh per material, in [mm] (built once per board: a new dict of the same
        meshes on every call; the board's parameters and layout are fixed)."""
        if getattr(self, "_meshes", None) is None:
            self._meshes = self._build_meshes()
        return dict(self._meshes)

    def _build_meshes(self) -> dict:
        import trimesh  # here, not at import: loading a scene file must not wait for it
        p = self.params
        cu = p.copper_um * 1e-3
        au = cu + p.enig_um * 1e-3
        board = trimesh.creation.box(extents=[p.size_mm, p.size_mm, p.thickness_mm])
        board.apply_translation([0, 0, -0.5 * p.thickness_mm])

        def slab(x0, y0, x1, y1, h):
            b = trimesh.creation.box(extents=[x1 - x0, y1 - y0, h])
            b.apply_translation([0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.5 * h])
            return b

        silver = [slab(*r, cu) for r in self.layout.silver_rects]
        gold = [slab(*r, au) for r in self.layout.gold_rects]
        for cx, cy, r in self.layout.gold_disks:
            c = trimesh.creation.cylinder(radius=r, height=au, sections=48)
            c.apply_translation([cx, cy, 0.5 * au])
            gold.append(c)
        out = {"substrate": board}
        if silver:
            out["silver"] = trimesh.util.concatenate(silver)
        if gold:
            out["gold"] = trimesh.util.concatenate(gold)
        return out

    def material_at(self, x, y) -> np.ndarray:
        """Top-most material label at board points (x, y) [mm]: 0 substrate, 1 silver, 2 gold;
        points off the board get :data:`MIXED`."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        lab = np.full(x.shape, SUBSTRATE, dtype=np.int8)
        for x0, y0, x1, y1 in self.layout.silver_rects:
            lab[(x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)] = SILVER
        for x0, y0, x1, y1 in self.layout.gold_rects:
            lab[(x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)] = GOLD
        for cx, cy, r in self.layout.gold_disks:
            lab[(x - cx) ** 2 + (y - cy) ** 2 <= r * r] = GOLD
        half = 0.5 * self.params.size_mm
        lab[(np.abs(x) > half) | (np.abs(y) > half)] = MIXED
        return lab

    # -- the object interface (scenes/__init__.py) -----------------------------------------
    classes = LABELS

    def shape_labels(self) -> dict[str, int]:
        """Shape id → class index of the meshes of :meth:`mitsuba_shapes`."""
        return {f"pcb_{name}": LABELS.index(name) for name in self.meshes()}

    def describe(self) -> dict:
        return {"kind": "pcb", "classes": list(LABELS), "params": self.params.to_dict()}

    def export_meshes(self, folder) -> dict:
        """``{shape id: (PLY path, BSDF dict)}``: one binary PLY per material."""
        paths, bsdfs = self.export_ply(folder), self.bsdfs()
        return {f"pcb_{m}": (p, bsdfs[m]) for m, p in paths.items()}

    def another(self, k: int = 1) -> "PCB":
        """Another board of the same kind: layout and texture seeds moved on by ``k`` and,
        where ``part_albedo_rel_std`` / ``part_alpha_log_std`` state a spread from board to
        board, the mask's mean albedo and each material's α drawn for board k
        (:func:`catadioptric.scenes.materials.part_scales`, one draw per material)."""
        from .materials import part_scales
        p = self.params
        change = dict(layout_seed=p.layout_seed + k, texture_seed=p.texture_seed + k)
        if k and (p.part_albedo_rel_std or p.part_alpha_log_std):
            draw = {m: part_scales(p.part_albedo_rel_std, p.part_alpha_log_std, seed=0, k=k,
                                   stream=i + 1) for i, m in enumerate(LABELS)}
            a = draw["substrate"]["alpha_scale"]
            change.update(
                substrate_albedo=float(np.clip(p.substrate_albedo
                                               * draw["substrate"]["albedo_scale"], 0.005, 0.95)),
                substrate_alpha=tuple(float(np.clip(x * a, 0.005, 1.0))
                                      for x in p.substrate_alpha),
                silver_alpha=float(np.clip(p.silver_alpha * draw["silver"]["alpha_scale"],
                                           0.005, 1.0)),
                gold_alpha=float(np.clip(p.gold_alpha * draw["gold"]["alpha_scale"],
                                         0.005, 1.0)))
        return PCB(dataclasses.replace(p, **change))

    def pixel_labels(self, points) -> np.ndarray:
        """Label per pixel from (H, W, S, 2) board points of S subsamples each (e.g.
        :meth:`catadioptric.simulator.rendering.scene.DistantScene.pixel_points`); MIXED where they disagree. This
        is the layout's own ground truth, independent of the renderer's geometry (the
        application uses the ray-traced :meth:`catadioptric.simulator.rendering.scene.DistantScene.pixel_labels`;
        the tests compare the two)."""
        points = np.asarray(points)
        lab = self.material_at(points[..., 0], points[..., 1])
        pure = np.all(lab == lab[..., :1], axis=-1)
        return np.where(pure, lab[..., 0], MIXED).astype(np.int8)

    # -- Mitsuba -------------------------------------------------------------------------
    def _bitmap(self, arr):
        from catadioptric.simulator.runtime import mi
        return {"type": "bitmap", "bitmap": mi.Bitmap(np.ascontiguousarray(arr, np.float32)),
                "raw": True, "filter_type": "bilinear", "wrap_mode": "clamp"}

    def _normalmap(self):
        p = self.params
        h = self.textures["height"]
        # scale the height field so that the RMS surface tilt is normal_tilt_deg
        gx, gy = np.gradient(h, p.size_mm / p.texture_res)
        rms = math.sqrt(float(np.mean(gx ** 2 + gy ** 2))) or 1.0
        s = math.tan(math.radians(p.normal_tilt_deg)) / rms
        n = np.stack([-s * gx, -s * gy, np.ones_like(h)], axis=-1)
        n /= np.linalg.norm(n, axis=-1, keepdims=True)
        return self._bitmap(0.5 * (n + 1.0))

    def bsdfs(self) -> dict[str, dict]:
        """Mitsuba BSDF dicts per material (see the module docstring)."""
        p, t = self.params, self.textures
        albedo = np.clip(p.substrate_albedo * (1 + p.albedo_rel_std * t["albedo"]), 0.01, 0.95)
        blend = 1.0 / (1.0 + np.exp(-1.5 * t["substrate_rough"]))  # in (0, 1)
        a_lo, a_hi = p.substrate_alpha

        def plastic(alpha):
            return {"type": "roughplastic", "distribution": "ggx", "alpha": float(alpha),
                    "int_ior": float(p.substrate_ior), "ext_ior": 1.0,
                    "diffuse_reflectance": self._bitmap(albedo), "nonlinear": False}

        def conductor(material, alpha, tex):
            a = np.clip(alpha * np.exp(p.alpha_log_std * tex), 0.02, 0.8)
            return {"type": "roughconductor", "material": material, "distribution": "ggx",
                    "alpha": self._bitmap(a)}

        raw = {
            "substrate": {"type": "blendbsdf", "weight": self._bitmap(blend),
                          "bsdf_0": plastic(a_lo), "bsdf_1": plastic(a_hi)},
            "silver": conductor("Ag", p.silver_alpha, t["silver_rough"]),
            "gold": conductor("Au", p.gold_alpha, t["gold_rough"]),
        }
        if p.normal_tilt_deg > 0:
            nm = self._normalmap()
            return {k: {"type": "normalmap", "normalmap": nm, "bsdf": v} for k, v in raw.items()}
        return raw

    def mitsuba_shapes(self) -> dict:
        """``{name: mi.Mesh}`` with BSDFs attached, ready for ``mi.load_dict``.

        Texture coordinates are the planar map u = (x + s/2)/s, v = (y + s/2)/s.
        """
        from .mesh import mitsuba_mesh
        bsdfs = self.bsdfs()
        s = self.params.size_mm
        out = {}
        for name, mesh in self.meshes().items():
            v = np.asarray(mesh.vertices, dtype=np.float32)
            uv = np.clip((v[:, :2] + 0.5 * s) / s, 0, 1)
            out[f"pcb_{name}"] = mitsuba_mesh(f"pcb_{name}", v, mesh.faces, bsdfs[name], uv=uv)
        return out

    def export_ply(self, directory) -> dict[str, str]:
        """Write one binary PLY per material (positions and the planar texture coordinates
        used in Mitsuba, no normals) into ``directory``; returns {material: path}."""
        import os

        from catadioptric.simulator.files.export import write_ply
        s = self.params.size_mm
        paths = {}
        for name, mesh in self.meshes().items():
            path = os.path.join(directory, f"pcb_{name}.ply")
            v = np.asarray(mesh.vertices)
            write_ply(path, v, mesh.faces, uv=np.clip((v[:, :2] + 0.5 * s) / s, 0, 1))
            paths[name] = path
        return paths
