"""Radiometric calibration of the device: the projector image that makes L(ω) arrive at F.

The radiance reaching the object point F from ω is L(ω) = K(θ)·E⊥·T(Φ(ω))
(:func:`catadioptric.simulator.optics.device.mirror_transfer`: mirror reflectance at incidence θ/2 and the GGX
lobe's peak; the ideal lens transmits everything; the projector's pixel-to-ray mapping is
exact; the faceted lens adds its transmittance, :func:`lens_transmittance`). K grows with θ (≈ 1/cos(θ/2): +41 % from the axis to the horizon), so a flat
projector image does not give a flat L. The calibration, like the paper's colorimeter
linearisation, is

    T(p) = L(Φ⁻¹(p)) · c(θ(p)),   c(θ) = K(θ_min) / K(θ) ∈ (0, 1],   E⊥ = 1 / K(θ_min),

so the projected image stays within the projector's range [0, 1] and a requested radiance
L ≤ 1 [W/(sr·m²), relative] arrives at F as L (the device's calibrated unit equals the
distant rung's). Directions near the rim lose up to 1 − c(90°) of the projector's range.

``Calibration.measured`` holds the check by rendering (``catadioptric validate-geometry``):
per basis direction, the radiance of a Lambertian probe at F under the calibrated device
divided by the distant rung's closed form ρ/π·∫_cap cos θ dω.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from .device import DeviceOptics, mirror_transfer
from ..errors import InputError
from .geometry import DeviceGeometry


@dataclasses.dataclass
class Calibration:
    """Per-direction calibration c(θ) on a grid of θ [rad], and the beam irradiance E⊥."""

    theta: np.ndarray
    factor: np.ndarray
    beam_irradiance: float
    transfer: np.ndarray
    measured: dict | None = None

    @classmethod
    def derive(cls, geometry: DeviceGeometry, optics: DeviceOptics | None = None, *,
               samples: int = 256, bsdf=None) -> "Calibration":
        """The calibration from the mirror BSDF's transfer K(θ) (no rendering): the BSDF of
        ``optics`` (default optics when None), or a given mirror ``mi.BSDF``."""
        theta = np.linspace(geometry.theta_min, geometry.theta_max, samples)
        if bsdf is None and optics is None:
            optics = DeviceOptics()
        k = mirror_transfer(geometry, optics, theta, bsdf=bsdf)
        if optics is not None and optics.lens == "faceted":
            k = k * lens_transmittance(geometry, optics, theta)
        if not np.all(k > 0):
            raise InputError("the mirror transfer is not positive over the band")
        kmin = float(k.min())
        return cls(theta=theta, factor=kmin / k, beam_irradiance=1.0 / kmin, transfer=k)

    def factor_at(self, theta) -> np.ndarray:
        """c(θ), linear in θ between grid points, clamped at the band's ends."""
        return np.interp(np.asarray(theta, dtype=float), self.theta, self.factor)

    def projector_map(self, raster) -> np.ndarray:
        """c(θ(p)) at the pixel centres of a :class:`~.patterns.ProjectorRaster` (N, N)
        float32: the factor the raster of a pattern is multiplied by so that, through the
        mirror, its radiance arrives at F as the pattern says (θ from ρ = |p| by Φ⁻¹)."""
        n = raster.shape[0]
        c = -raster.half_width_mm + (np.arange(n) + 0.5) * raster.pixel_mm
        yy, xx = np.meshgrid(c, c, indexing="ij")
        theta, _ = raster.geometry.phi_inverse(np.hypot(xx, yy), 0.0)
        return self.factor_at(theta).astype(np.float32)

    def to_dict(self) -> dict:
        return {"theta_deg": np.degrees(self.theta).round(6).tolist(),
                "factor": self.factor.round(7).tolist(),
                "transfer_per_sr": self.transfer.round(6).tolist(),
                "beam_irradiance": self.beam_irradiance,
                "rim_factor": float(self.factor[-1]),
                "model": "T = L·c(θ), c = K(θ_min)/K(θ), E⊥ = 1/K(θ_min); K from the mirror BSDF",
                "measured": self.measured}

    @classmethod
    def from_dict(cls, d: dict) -> "Calibration":
        return cls(theta=np.radians(np.asarray(d["theta_deg"], float)),
                   factor=np.asarray(d["factor"], float),
                   beam_irradiance=float(d["beam_irradiance"]),
                   transfer=np.asarray(d["transfer_per_sr"], float),
                   measured=d.get("measured"))


def lens_transmittance(geometry: DeviceGeometry, optics: DeviceOptics, theta, *,
                       n_rays: int = 40000, bins: int = 20) -> np.ndarray:
    """Power transmittance of the faceted Fresnel lens for the ray that reaches the mirror
    at Φ(θ): two Fresnel interfaces times the fraction of rays that leave through their
    facet (not a draft wall), traced through the lens mesh in bins of radius
    (:func:`catadioptric.simulator.optics.fresnel_lens.trace_lens`). 1 for the ideal lens."""
    theta = np.asarray(theta, dtype=float)
    if optics.lens == "ideal":
        return np.ones_like(theta)
    from .fresnel_lens import trace_lens
    res = trace_lens(n_rays=n_rays, aperture_mm=geometry.rim_radius_mm, bins=bins,
                     focal_length_mm=optics.lens_focal_length_mm,
                     radius_mm=optics.lens_radius_mm, pitch_mm=optics.lens_pitch_mm,
                     z_mm=optics.lens_z_mm)
    edges = np.linspace(0.0, geometry.rim_radius_mm, bins + 1)
    b = np.clip(np.digitize(res["radius_mm"], edges) - 1, 0, bins - 1)
    t = np.where(res["intended"], res["transmittance"], 0.0)
    per_bin = np.array([t[b == j].mean() for j in range(bins)])
    rho = 2 * geometry.focal_length_mm * np.tan(theta / 2)
    return np.interp(rho, 0.5 * (edges[:-1] + edges[1:]), per_bin)


def lambertian_cap_radiance(basis, albedo: float) -> np.ndarray:
    """The distant rung's radiance of a Lambertian probe at F under each unit cap,
    ρ/π·∫_cap cos θ dω [W/(sr·m²)] (closed form, :func:`geometry.cap_cosine_integral`).
    Caps must lie inside the band (the default basis does)."""
    from .geometry import cap_cosine_integral
    return albedo / math.pi * cap_cosine_integral(basis.theta, basis.delta)
