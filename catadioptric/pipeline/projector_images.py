"""What a real projector must show for a weights file: each capture's pattern as the
projector's drive levels, at its native resolution and bit depth.

The pattern L over the hemisphere becomes the lens-plane image T(p) = L(Φ⁻¹(p))·c(θ(p))
(eq. 5; c the calibration, so that radiance L arrives at F), linear relative radiance in
[0, 1]; the projector, linearised for γ, is driven with x = T^(1/γ) quantised to
2^bits − 1 levels — the same transfer as the simulator's projector model
(:class:`catadioptric.simulator.capture.camera.ProjectorModel`), which emits (x)^γ. The way
back (:func:`emitted`, :func:`weights_from_image`) recovers the weights over the basis from
an image read back, within the quantisation.
"""
from __future__ import annotations

import numpy as np

from catadioptric.simulator.errors import InputError

#: bit depths a PNG carries
BITS = (8, 16)


def projector_raster(cfg, *, resolution: int):
    """(raster, calibration map) of the scene's device at ``resolution``² projector pixels:
    :class:`~catadioptric.simulator.optics.patterns.ProjectorRaster` over the lens plane
    [−R, R]² (R the rim radius [mm]) and c(θ(p)) (N, N)."""
    from catadioptric.simulator.optics.calibration import Calibration
    from catadioptric.simulator.optics.patterns import ProjectorRaster
    geometry = cfg.device
    basis = cfg.basis.patterns(geometry)
    raster = ProjectorRaster(basis, geometry, resolution=resolution)
    return raster, Calibration.derive(geometry, cfg.optics).projector_map(raster)


def drive_levels(pattern, raster, cal_map, *, gamma: float, bits: int) -> np.ndarray:
    """The drive levels (N, N) uint8 or uint16 that make the projector emit ``pattern``:
    round((T clipped to [0, 1])^(1/γ) · (2^bits − 1))."""
    if bits not in BITS:
        raise InputError(f"projector bit depth must be 8 or 16, got {bits!r}")
    if not (np.isfinite(gamma) and 0.1 <= gamma <= 10):
        raise InputError(f"projector gamma must be in [0.1, 10], got {gamma!r}")
    T = np.clip(raster.image(pattern).astype(np.float64) * cal_map, 0.0, 1.0)
    q = 2 ** bits - 1
    return np.round(T ** (1.0 / gamma) * q).astype(np.uint8 if bits == 8 else np.uint16)


def emitted(levels, *, gamma: float, bits: int) -> np.ndarray:
    """The relative radiance (N, N) a projector linearised for γ emits at drive ``levels``."""
    return (np.asarray(levels, np.float64) / (2 ** bits - 1)) ** gamma


def weights_from_image(T, raster, cal_map) -> np.ndarray:
    """Φ⁻¹ of a lens-plane image T (N, N): the weights over the basis (m,) whose raster,
    times the calibration, is nearest to T in least squares (the raster's coverage matrix,
    pixels × caps)."""
    from scipy.sparse.linalg import lsqr
    A = raster.matrix
    b = (np.asarray(T, np.float64) / cal_map).ravel()
    return lsqr(A, b, atol=1e-12, btol=1e-12, iter_lim=10_000)[0]


def exposure_of(capture_model: dict | None, part: str) -> dict:
    """The exposure [t_FW] and frames a weights file's capture model gives ``part``
    (empty without a capture model)."""
    for c in (capture_model or {}).get("captures", []):
        if c.get("name") == part:
            return {"exposure_t_fw": c.get("exposure_t_fw"), "frames": c.get("frames")}
    return {}


def export_plan(patterns, info: dict) -> list[dict]:
    """One entry per projector image, in capture order: the part's name, its row, its side
    (``+``, ``-`` or empty for a single pattern), the row's scale (score = s⁺·g(L⁺) −
    s⁻·g(L⁻), or s·g(L)) and, from a capture model, its exposure and frames."""
    rows = {p: r for r in info.get("rows", []) for p in r["parts"]}
    model = info.get("capture_model")
    plan = []
    for k, p in enumerate(patterns):
        r = rows.get(p.name, {})
        side = "" if r.get("kind", "single") == "single" else (
            "+" if p.name == r["parts"][0] else "-")
        scale = (r.get("scale") if side == "" else
                 r.get("scale_pos") if side == "+" else r.get("scale_neg"))
        plan.append({"index": k, "part": p.name, "row": r.get("name", p.name), "side": side,
                     "scale": scale, **exposure_of(model, p.name)})
    return plan


__all__ = ["BITS", "projector_raster", "drive_levels", "emitted", "weights_from_image",
           "exposure_of", "export_plan"]
