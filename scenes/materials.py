"""The material library: named Mitsuba BSDFs (grayscale, ``*_mono`` variants) for the parts
machine vision inspects, each with its source and a default within-class variation.

Optical constants of metals are Mitsuba's spectral presets (collapsed to luminance-weighted
η, k in the mono variants: Ag 0.126/3.415, Al 1.020/6.794, Au 0.403/2.669, Cu 0.783/2.741,
Cr 3.135/4.404) or, where Mitsuba has none, a published value at ≈ 550 nm. Roughness:
where a published BRDF fit exists it is used (Ward 1992, Table 1); for PCB finishes,
solder mask, FR4, anodised aluminium and ceramics no published roughness or albedo
measurement was found — their values are *assumed* mid-range choices, marked so in
``source``, fixed before any classification was run and never tuned for one method.

GGX α is used throughout except for Ward's brushed aluminium, whose α is the RMS slope of
his anisotropic Gaussian fit and maps onto ``beckmann`` (same peak D(0) = 1/(πα²)).

Within-class variation (:func:`bsdf`): the albedo is multiplied by 1 + r·N₁(x) and α by
exp(s·N₂(x)), N₁, N₂ unit Gaussian random fields of correlation length ``scale_mm``
(:func:`catadioptric.scenes.noise.gaussian_field`) over the object's texture coordinates. The defaults
(relative albedo std 0.15, α log-std 0.3) follow the rule ln(α_max/α_min)/4 over the ranges
the sources span; no published within-class distributions were found.

From part to part (:func:`part_scales`, a scene's ``part_albedo_rel_std`` and
``part_alpha_log_std``): each part's material has its own mean albedo and α, the nominal
ones × (1 + r·z₁) and × exp(s·z₂), before the within-part fields above: another batch of
mask, another finish. No default: a scene states it (0 = every part alike).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from catadioptric.simulator import checks as ck
from catadioptric.simulator.errors import InputError

from .noise import gaussian_field

WARD_1992 = ("G. J. Ward, 'Measuring and modeling anisotropic reflection', SIGGRAPH 1992, "
             "Table 1")
JC_1972 = "P. B. Johnson, R. W. Christy, Phys. Rev. B 6, 4370 (1972)"
MITSUBA = "Mitsuba 3 conductor preset"


@dataclasses.dataclass(frozen=True)
class Material:
    """A library entry: ``base`` is the Mitsuba BSDF dict without variation."""

    name: str
    description: str
    base: dict
    source: str
    albedo_rel_std: float = 0.15
    alpha_log_std: float = 0.3

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _plastic(alpha, albedo, ior=1.5):
    return {"type": "roughplastic", "distribution": "ggx", "alpha": alpha, "int_ior": ior,
            "ext_ior": 1.0, "diffuse_reflectance": albedo, "nonlinear": False}


def _conductor(alpha, material=None, eta=None, k=None):
    d = {"type": "roughconductor", "distribution": "ggx", "alpha": alpha}
    if material:
        d["material"] = material
    else:
        d.update(eta=eta, k=k)
    return d


LIBRARY = {m.name: m for m in [
    Material("solder_mask_green", "solder mask (epoxy-acrylate, green) over FR4",
             _plastic(0.08, 0.12, 1.55),
             "assumed: no published roughness/albedo found; IOR 1.50–1.60 of epoxy-acrylate "
             "resins; α 0.03–0.08 (glossy) to 0.15–0.3 (matte) masks; green mask ≈ 0.12 gray"),
    Material("solder_mask_black", "solder mask (black)", _plastic(0.08, 0.03, 1.55),
             "assumed: no published data found; albedo 0.02–0.05 of black coatings"),
    Material("fr4", "bare FR4 laminate (glass-epoxy)", _plastic(0.15, 0.35, 1.55),
             "assumed: no published data found; albedo 0.25–0.5 (translucent laminate)"),
    Material("copper", "bare copper", _conductor(0.08, "Cu"),
             f"η, k: {MITSUBA} Cu ({JC_1972}); α assumed (0.03–0.2, no PCB data found)"),
    Material("copper_oxidised", "oxidised (tarnished) copper, Cu₂O film",
             _conductor(0.15, "Cu2O"),
             f"η, k: {MITSUBA} Cu2O; α assumed; thin-film interference colours not modelled"),
    Material("enig_gold", "ENIG (electroless nickel, immersion gold)",
             _conductor(0.2, "Au"),
             f"η, k: {MITSUBA} Au ({JC_1972}): the 0.05–0.2 µm gold (IPC-4552) is thicker than "
             "its ≈ 16 nm optical depth, so bulk gold optics apply; α assumed (satin finish "
             "over micro-rough nickel)"),
    Material("immersion_silver", "immersion silver finish", _conductor(0.1, "Ag"),
             f"η, k: {MITSUBA} Ag ({JC_1972}); α assumed (0.03–0.15); tarnish not modelled"),
    Material("hasl_tin", "HASL solder (tin / tin-lead)", _conductor(0.05, eta=2.3, k=4.5),
             "η, k between Sn (n 2.38, k 4.73 at 633 nm, Filmetrics) and Pb (n 2.55, k 4.18 at "
             "551 nm, Mathewson & Myers, Phys. Scr. 4, 291 (1971)); α assumed (0.02–0.1 for "
             "SnPb; lead-free HASL is frostier, 0.1–0.3)"),
    Material("aluminium_black_anodised", "black anodised aluminium (dyed Al₂O₃ layer)",
             _plastic(0.2, 0.03, 1.65),
             "assumed: reflectance 2–5 % of black anodised samples (Marshall et al., Proc. SPIE "
             "9147 (2014) measure such samples; numbers not retrieved); IOR below sapphire's "
             "1.77 (Malitson 1962)"),
    Material("aluminium_brushed", "brushed aluminium (anisotropic; u along the brushing)",
             {"type": "roughconductor", "material": "Al", "distribution": "beckmann",
              "alpha_u": 0.088, "alpha_v": 0.13},
             f"η, k: {MITSUBA} Al; α_u = 0.088 along the grooves, α_v = 0.13 across: "
             f"{WARD_1992}, lightly brushed aluminium"),
    Material("stainless_steel", "stainless steel (austenitic, polished)",
             _conductor(0.05, eta=2.04, k=3.67),
             "η, k at 550 nm: Karlsson & Ribbing, J. Appl. Phys. 53, 6340 (1982); α assumed "
             "(0.03 polished to 0.2 bead-blasted)"),
    Material("paint_matte", "matte paint (latex)", _plastic(0.26, 0.5),
             f"α: latex paints α 0.04–0.26 in {WARD_1992} (the matte end); albedo set per scene"),
    Material("paint_glossy", "glossy paint (enamel)", _plastic(0.08, 0.5),
             f"α: enamel-finished metal α 0.080/0.096 in {WARD_1992}; albedo set per scene"),
    Material("ceramic", "ceramic (alumina, glazed)", _plastic(0.071, 0.7, 1.77),
             f"α: white ceramic tile α 0.071 in {WARD_1992}; IOR of alumina 1.77 (Malitson "
             "1962); albedo 0.7–0.9 assumed"),
]}

#: α and albedo parameter names of the BSDF types used here
_ALPHA_KEYS = ("alpha", "alpha_u", "alpha_v")
_ALBEDO_KEYS = ("diffuse_reflectance", "reflectance")
#: BSDFs whose α Mitsuba takes as a texture
_TEXTURED_ALPHA = ("roughconductor", "roughdielectric")
BSDF_TYPES = ("diffuse", "roughplastic", "plastic", "roughconductor", "conductor",
              "roughdielectric", "dielectric", "thindielectric", "blendbsdf", "twosided",
              "normalmap", "bumpmap", "principled", "measured")


#: Mitsuba's named indices of refraction (``int_ior`` / ``ext_ior`` as a string).
_IOR_NAMES = ("vacuum", "helium", "hydrogen", "air", "carbon dioxide", "water", "acetone",
              "ethanol", "carbon tetrachloride", "glycerol", "benzene", "silicone oil",
              "bromine", "water ice", "fused quartz", "pyrex", "acrylic glass",
              "polypropylene", "bk7", "sodium chloride", "amber", "pet", "diamond")


def _ior(v):
    if isinstance(v, str):
        return None if v in _IOR_NAMES else f"a number in (0, 10] or one of {list(_IOR_NAMES)}"
    return ck.num(0, 10, open_lo=True)(v)


def _reflectance(v):
    return None if isinstance(v, dict) else ck.num(0, 1)(v)  # a number, or a texture table


#: The keys an inline BSDF table may hold, with their types and ranges (Mitsuba 3's
#: parameters of the types in :data:`BSDF_TYPES`; nested BSDFs are checked the same way).
INLINE_CHECKS = {
    "alpha": ck.num(0, 2, open_lo=True), "alpha_u": ck.num(0, 2, open_lo=True),
    "alpha_v": ck.num(0, 2, open_lo=True), "distribution": ck.one_of("beckmann", "ggx"),
    "int_ior": _ior, "ext_ior": _ior, "eta": ck.num(0, 10, open_lo=True), "k": ck.num(0, 20),
    "material": ck.one_of(*ck.MITSUBA_CONDUCTORS), "sample_visible": ck.boolean(),
    "nonlinear": ck.boolean(), "diffuse_reflectance": _reflectance,
    "reflectance": _reflectance, "specular_reflectance": _reflectance,
    "specular_transmittance": _reflectance, "base_color": _reflectance,
    "weight": _reflectance, "roughness": ck.num(0, 1), "metallic": ck.num(0, 1),
    "specular": ck.num(0, 1), "anisotropic": ck.num(0, 1), "scale": ck.num(0, 1e3),
    "filename": ck.text(max_len=4096), "id": ck.text(max_len=200),
}


def check_inline(spec: dict, where: str = "inline material") -> None:
    """Every key of an inline BSDF table known, of its type and in range (nested BSDF tables
    of ``blendbsdf``/``twosided``/``normalmap``/``bumpmap`` too), so that a bad value is a
    one-line error naming the key here, not an error inside Mitsuba at render time."""
    if spec.get("type") not in BSDF_TYPES:
        raise InputError(f"{where} needs 'type' = one of {list(BSDF_TYPES)}, got "
                         f"{spec.get('type')!r}")
    for key, v in spec.items():
        if key == "type":
            continue
        if isinstance(v, dict) and "type" in v and v["type"] in BSDF_TYPES:
            check_inline(v, f"{where}.{key}")
            continue
        if key not in INLINE_CHECKS:
            raise InputError(f"{where}: unknown key {key!r}; known keys: "
                             f"{sorted(INLINE_CHECKS)}")
        msg = INLINE_CHECKS[key](v)
        if msg:
            raise InputError(f"{where} {key} = {v!r}: must be {msg}")


def lookup(spec) -> tuple[dict, Material | None]:
    """The base BSDF of a material name or an inline BSDF dict; raises ``ValueError`` for an
    unknown name or a dict without a known ``type``."""
    if isinstance(spec, str):
        if spec not in LIBRARY:
            raise InputError(f"unknown material {spec!r}; the library has {sorted(LIBRARY)} "
                             "(or give an inline Mitsuba BSDF table with a 'type')")
        m = LIBRARY[spec]
        return dict(m.base), m
    if isinstance(spec, dict):
        check_inline(spec)
        return dict(spec), None
    raise InputError(f"material must be a library name or a BSDF table, got {spec!r}")


def _texture(arr):
    from catadioptric.simulator.runtime import mi
    return {"type": "bitmap", "bitmap": mi.Bitmap(np.ascontiguousarray(arr, np.float32)),
            "raw": True, "filter_type": "bilinear", "wrap_mode": "clamp"}


def bsdf(spec, *, albedo=None, albedo_rel_std=None, alpha_log_std=None, scale_mm=0.3,
         size_mm=20.0, res=256, seed=0, albedo_scale=1.0, alpha_scale=1.0) -> dict:
    """A Mitsuba BSDF dict for ``spec`` (library name or inline dict) with within-class
    variation: albedo × (1 + r·N₁), α × exp(s·N₂) over the texture square of side
    ``size_mm`` (the object's planar texture coordinates), ``res`` texels. ``None`` takes
    the library entry's defaults (0 for inline dicts); 0 switches a variation off.
    ``albedo`` replaces the base albedo (e.g. a paint's colour in gray). ``albedo_scale``
    and ``alpha_scale`` multiply the base albedo and α before that variation: one part's
    draw of the spread from part to part (:func:`part_scales`)."""
    d, m = lookup(spec)
    if albedo_scale <= 0 or alpha_scale <= 0:
        raise InputError("albedo_scale and alpha_scale must be > 0")
    r = (m.albedo_rel_std if m else 0.0) if albedo_rel_std is None else float(albedo_rel_std)
    s = (m.alpha_log_std if m else 0.0) if alpha_log_std is None else float(alpha_log_std)
    if r < 0 or s < 0:
        raise InputError("albedo_rel_std and alpha_log_std must be >= 0")
    rng = np.random.default_rng(seed)
    if albedo is not None:
        keys = [k for k in _ALBEDO_KEYS if k in d]
        if not keys:
            raise InputError(f"material {spec!r} has no albedo to set")
        d[keys[0]] = float(albedo)
    for keys, scale, hi in ((_ALBEDO_KEYS, albedo_scale, 0.95), (_ALPHA_KEYS, alpha_scale, 1.0)):
        for k in keys if scale != 1.0 else ():
            if k in d and isinstance(d[k], (int, float)):
                d[k] = float(np.clip(d[k] * scale, 0.005, hi))
    for k in _ALBEDO_KEYS:
        if k in d and isinstance(d[k], (int, float)) and r > 0:
            n = gaussian_field(res, size_mm, scale_mm, rng)
            d[k] = _texture(np.clip(d[k] * (1 + r * n), 0.005, 0.95)[..., None])
    alpha_keys = [k for k in _ALPHA_KEYS if k in d and isinstance(d[k], (int, float))]
    if alpha_keys and s > 0:
        n = gaussian_field(res, size_mm, scale_mm, rng)  # one field: u and v scale together
        if d["type"] in _TEXTURED_ALPHA:
            for k in alpha_keys:
                d[k] = _texture(np.clip(d[k] * np.exp(s * n), 0.005, 1.0)[..., None])
        else:
            # α of this BSDF cannot be textured (e.g. roughplastic): a blend of the lobes at
            # α·e^(−s) and α·e^(+s), weighted by a logistic of the field, spreads it alike
            lo, hi = dict(d), dict(d)
            for k in alpha_keys:
                lo[k] = float(np.clip(d[k] * np.exp(-s), 0.005, 1.0))
                hi[k] = float(np.clip(d[k] * np.exp(s), 0.005, 1.0))
            d = {"type": "blendbsdf", "weight": _texture((1 / (1 + np.exp(-1.5 * n)))[..., None]),
                 "bsdf_0": lo, "bsdf_1": hi}
    return d


def has_albedo(spec) -> bool:
    """Whether the material's BSDF has a numeric albedo that a spread can scale."""
    d, _ = lookup(spec)
    return any(isinstance(d.get(k), (int, float)) for k in _ALBEDO_KEYS)


def stream(spec) -> int:
    """A stable number for a material (name or inline table): the stream of its draws."""
    import hashlib
    import json
    return int(hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:12], 16)


def part_scales(albedo_rel_std: float, alpha_log_std: float, *, seed: int, k: int,
                stream: int = 0) -> dict:
    """One part's draw of a material's spread from part to part: its albedo × (1 + r·z₁)
    (clipped to [0.2, 1.8]) and its α × exp(s·z₂), z₁, z₂ standard normal from (seed, k,
    stream); part k = 0 is the nominal part (both scales 1). r: relative std of the mean
    albedo between parts [1]; s: std of ln α between parts [1]. Returns ``{"albedo_scale":
    …, "alpha_scale": …}``, the keywords of :func:`bsdf`."""
    if k == 0:
        return {"albedo_scale": 1.0, "alpha_scale": 1.0}
    z1, z2 = np.random.default_rng([int(seed), int(k), int(stream), 0x5CA1E]).normal(size=2)
    return {"albedo_scale": float(np.clip(1 + float(albedo_rel_std) * z1, 0.2, 1.8)),
            "alpha_scale": float(np.exp(float(alpha_log_std) * z2))}


def table() -> list[dict]:
    """The library as rows (name, description, BSDF, source)."""
    return [m.to_dict() for m in LIBRARY.values()]
