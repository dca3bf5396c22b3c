"""The objectives of a sweep point: each function takes (cfg, :class:`ObjectiveSettings`) and
returns
{name: value} (and ``<name>_se`` where measured); their directions and the Pareto front."""
from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from catadioptric.simulator import checks as ck


@dataclasses.dataclass(frozen=True)
class ObjectiveSettings:
    """``[objective_settings]`` of a sweep file: what the objectives render with.

    radius_mm: the object's radius for the field and the parallax [mm]; spp, seeds,
    field_resolution: the field profile's renders (light paths per pixel, seeds ≥ 2 for its
    SE, pixels); accuracy_resolution, series_spp: the accuracy objectives' series (None:
    the sweep scene's ``[render] series_spp``, as every command takes it)."""

    radius_mm: float = 10.0
    spp: int = 64
    field_resolution: int = 32
    seeds: int = 2
    accuracy_resolution: int = 48
    series_spp: int | None = None

    def __post_init__(self):
        ck.check_fields(dataclasses.asdict(self), {
            "radius_mm": ck.num(0, 1e3, open_lo=True), "spp": ck.int_in(1, 1 << 20),
            "field_resolution": ck.int_in(4, 4096), "seeds": ck.int_in(2, 64),
            "accuracy_resolution": ck.int_in(4, 4096),
            "series_spp": lambda v: None if v is None else ck.int_in(2, 1 << 20)(v)},
            "[objective_settings]")


OBJECTIVE_DEFAULTS = dataclasses.asdict(ObjectiveSettings())


def _geometry_optics(cfg):
    from catadioptric.simulator.optics.device import scaled_optics
    g, optics = cfg.device, cfg.optics
    if "lens_radius_mm" not in cfg.given("optics") and optics.lens_radius_mm < g.rim_radius_mm:
        optics = scaled_optics(optics, g)  # a lens that covers the rim, same field of view
    optics.check(g)
    return g, optics


def obj_field(cfg, s):
    """Field homogeneity (irradiance at the object's edge over the centre) and the share of
    the projector's power on the object: the mean over ``seeds`` renders, with its SE."""
    from catadioptric.device.checks import field_profile
    g, optics = _geometry_optics(cfg)
    runs = [field_profile(g, optics, resolution=s.field_resolution, spp=s.spp,
                          samples=2, object_radius_mm=min(s.radius_mm, g.hole_radius_mm),
                          radius_mm=g.hole_radius_mm, seed=k) for k in range(max(2, s.seeds))]
    out = {}
    for name, key in (("field_homogeneity", "relative_at_object_edge"),
                      ("power_on_object", "efficiency")):
        v = np.array([r[key] for r in runs])
        out[name] = float(v.mean())
        out[name + "_se"] = float(v.std(ddof=1) / math.sqrt(v.size))
    return out


def obj_crosstalk(cfg, s):
    from catadioptric.device.checks import calibration_check
    g, optics = _geometry_optics(cfg)
    basis = cfg.basis.patterns(g)
    outer = [int(np.argmax(basis.theta))]
    kw = dict(method="camera", caps=outer, spp=max(8, s.spp // 4),
              seeds=tuple(range(1, s.seeds + 1)))
    one = calibration_check(g, optics, basis, mirror_scatters=1, **kw)
    full = calibration_check(g, optics, basis, **kw)
    r1, rn = one["ratio"][0], full["ratio"][0]
    se = rn / r1 * math.hypot(one["se"][0] / r1, full["se"][0] / rn)
    return {"crosstalk_outer_ring": rn / r1 - 1, "crosstalk_outer_ring_se": se,
            "calibrated_error": full["max_abs_relative_difference"],
            "calibrated_error_se": full["se"][0]}


def obj_parallax(cfg, s):
    from catadioptric.device.checks import parallax
    g, _ = _geometry_optics(cfg)
    p = parallax(g, radii_mm=(s.radius_mm,))
    return {"parallax_deg": p["max_deg"][0], "parallax_rms_deg": p["rms_deg"][0]}


def obj_basis(cfg, s):
    from ..stability.basis import SMOOTH_PATTERNS, band_coverage, truncation_error
    b = cfg.basis.patterns(cfg.device)
    return {"band_coverage": band_coverage(b),
            "truncation_error": float(np.mean([truncation_error(b, f)
                                               for f in SMOOTH_PATTERNS.values()]))}


def accuracy_config(cfg, s: ObjectiveSettings):
    """The scene the accuracy objectives render: the point's, at ``accuracy_resolution``,
    with the objective settings' ``series_spp`` where the sweep file sets it."""
    return cfg.replace(where="sweep point", camera={"resolution": s.accuracy_resolution},
                       render={"series_spp": s.series_spp})


def obj_accuracy(cfg, s):
    """Cross-validated accuracy (5 folds) of uniform light, FDA (all discriminants), PCA
    (3), forward selection (4 images), with the series' time and worst-class noise, on the
    point's rung (``auto``, the default, resolved for the point's device and object; local
    and collimated render the distant rung)."""
    from catadioptric.simulator.optics.patterns import uniform_pattern

    from catadioptric.output.results import se
    from catadioptric.pipeline.renderers import Renderers
    from catadioptric.pipeline.series import DemoSettings
    from catadioptric.pipeline.setup import build_setup
    from catadioptric.pipeline.accuracy import method_accuracies
    from catadioptric.pipeline.rung import resolve_rung
    c = resolve_rung(accuracy_config(cfg, s), quiet=True)[0]  # auto: for this point's device
    rung = c.render.rung if c.render.rung in ("distant", "device") else "distant"
    setup = build_setup(c, rung=rung)
    settings = DemoSettings.from_scene(c, seed=1)
    rr = Renderers(setup, settings)
    t0 = time.perf_counter()
    a = rr.series(1, c.render.series_spp).render_basis()
    secs = time.perf_counter() - t0
    b = rr.series(2, c.render.series_spp).render_basis()
    m = setup.mask
    X = a.reshape(a.shape[0], -1).T[m]
    y = setup.y
    lab = setup.labels.ravel()[m]
    rel = np.abs(a - b).reshape(a.shape[0], -1).T[m] / np.sqrt(2)
    noise = max(float(np.sqrt(np.mean(rel[lab == k] ** 2)) / X[lab == k].mean())
                for k in np.unique(lab))
    U = rr.pattern(1, settings.emitter_samples).render([uniform_pattern()])[0].ravel()[m]
    acc = method_accuracies(X, y, U, shrinkage=settings.fda_shrinkage, seed=1,
                            n_splits=max(2, min(5, int(np.bincount(y).min()))))
    out = {f"accuracy_{k}": v for k, v in acc.items()}
    for k in list(out):
        out[k + "_se"] = se(out[k], y.size)
    return {**out, "series_seconds": secs, "series_noise": noise}


OBJECTIVES = {  # objective name → the function that computes it (several at once)
    "field_homogeneity": obj_field, "power_on_object": obj_field,
    "crosstalk_outer_ring": obj_crosstalk, "calibrated_error": obj_crosstalk,
    "parallax_deg": obj_parallax, "band_coverage": obj_basis, "truncation_error": obj_basis,
    "accuracy_uniform": obj_accuracy, "accuracy_fda": obj_accuracy,
    "accuracy_pca_3": obj_accuracy, "accuracy_fs_4": obj_accuracy,
    "series_seconds": obj_accuracy, "series_noise": obj_accuracy,
}


def pareto(points, directions) -> list[int]:
    """Indices of the non-dominated points (each objective minimised or maximised)."""
    P = np.array([[v if d == "minimize" else -v for v, d in zip(p, directions)] for p in points])
    keep = []
    for i, p in enumerate(P):
        if not any(np.all(q <= p) and np.any(q < p) for j, q in enumerate(P) if j != i):
            keep.append(i)
    return keep


DIRECTIONS = {"field_homogeneity": "maximize", "power_on_object": "maximize",
              "crosstalk_outer_ring": "minimize", "calibrated_error": "minimize",
              "parallax_deg": "minimize", "band_coverage": "maximize",
              "truncation_error": "minimize", "accuracy_uniform": "maximize",
              "accuracy_fda": "maximize", "accuracy_pca_3": "maximize",
              "accuracy_fs_4": "maximize", "series_seconds": "minimize",
              "series_noise": "minimize"}
