"""Camera and projector models: linear camera with optional noise, quantisation and HDR merge;
projector with a native gamma, its linearisation and optional quantisation. All off by default.

Units: the camera's *signal* is radiance [W/(sr·m²)] × ``exposure`` (1.0 = full scale, the
full well); read noise is in electrons [e⁻ RMS per frame], as every command and scene file
gives it. :meth:`CameraModel.capture` returns radiance again (signal / exposure), so
captured images are comparable with rendered ones whatever the exposure. The frames are
read by :func:`catadioptric.simulator.capture.budget.read_frames`, the frame model the
budget studies and ``design`` use: a capture of exposure t [t_FW] at the reference radiance
R_ref there is a ``CameraModel`` of exposure t/R_ref (:meth:`CameraModel.at_budget`).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from ..errors import InputError
from .budget import read_frames


@dataclasses.dataclass(frozen=True)
class CameraModel:
    """Linear camera (the paper assumes a linear response, eq. 2).

    exposure: gain from radiance [W/(sr·m²)] to signal (1.0 = full scale). full_well:
    photo-electrons at full scale, for Poisson shot noise (0 = none, and then no read noise).
    read_noise_e: Gaussian read noise [e⁻ RMS per frame] (0 = none; needs a full well).
    bit_depth: ADC bits over the full well, above a black level of 6 σ_r (0 = float, no
    clipping). frames: the exposure split into this many equal frames, each read (and
    clipped at the full well) on its own and summed (averaging, the simplest HDR: every
    frame adds its read noise). hdr_exposures: several exposures merged into one HDR image
    (paper: HDR capture): each pixel is the weighted mean of signal/exposure over the
    exposures where it is not saturated.
    """

    exposure: float = 1.0
    full_well: float = 0.0
    read_noise_e: float = 0.0
    bit_depth: int = 0
    hdr_exposures: tuple = ()
    frames: int = 1

    def __post_init__(self):
        if not self.exposure > 0:
            raise InputError(f"camera exposure must be > 0, got {self.exposure!r}")
        if self.full_well < 0 or self.read_noise_e < 0:
            raise InputError("camera full_well and read_noise_e must be >= 0")
        if self.read_noise_e > 0 and self.full_well == 0:
            raise InputError(f"camera read_noise_e = {self.read_noise_e:g} e⁻ needs a full "
                             "well (full_well > 0 e⁻): the electrons are counted against it")
        if not (0 <= int(self.bit_depth) <= 32):
            raise InputError(f"camera bit_depth must be in [0, 32], got {self.bit_depth!r}")
        if not (isinstance(self.frames, (int, np.integer)) and not isinstance(self.frames, bool)
                and self.frames >= 1):
            raise InputError(f"camera frames must be an integer >= 1, got {self.frames!r}")
        object.__setattr__(self, "hdr_exposures", tuple(float(e) for e in self.hdr_exposures))
        if any(e <= 0 for e in self.hdr_exposures):
            raise InputError("camera hdr_exposures must be positive")
        if self.hdr_exposures and self.frames > 1:
            raise InputError("camera: frames and hdr_exposures are two ways to extend the "
                             "range; give one")

    @classmethod
    def at_budget(cls, sensor, *, t: float, r_ref: float, frames: int) -> "CameraModel":
        """The capture of exposure ``t`` [t_FW] in ``frames`` frames by ``sensor`` (a
        :class:`~catadioptric.simulator.capture.budget.Sensor`), R_ref [W/(sr·m²)] the
        radiance that fills its well in t_FW: the same draws as
        :func:`~catadioptric.simulator.capture.budget.capture` with that many frames."""
        return cls(exposure=float(t) / float(r_ref), full_well=float(sensor.full_well),
                   read_noise_e=float(sensor.read_noise), bit_depth=int(sensor.adc_bits),
                   frames=int(frames))

    @property
    def is_ideal(self) -> bool:
        return (self.full_well == 0 and self.read_noise_e == 0 and self.bit_depth == 0
                and not self.hdr_exposures)

    def check(self, max_radiance: float = 100.0) -> "CameraModel":
        """Raise ``InputError`` now for settings the capture cannot apply (e.g. a full well
        whose photo-electron counts overflow the Poisson sampler), by capturing a ramp up
        to ``max_radiance`` before anything is rendered."""
        if self.is_ideal:
            return self
        rng = np.random.default_rng(0)
        ramp = np.linspace(0.0, max_radiance, 16)
        try:
            out = self.capture(ramp, rng)
        except ValueError as e:
            raise InputError(f"camera: these settings cannot be applied ({e}); full_well × "
                             "exposure × radiance must stay below ≈ 1e15 photo-electrons"
                             ) from None
        if not np.all(np.isfinite(out)):
            raise InputError("camera: these settings give non-finite captures")
        return self

    def _single(self, signal, rng):
        """Signal [full scale 1] read in ``frames`` frames: electrons against the full well
        (or, without one, the signal itself, quantised over [0, 1])."""
        s = np.clip(np.asarray(signal, dtype=np.float64), 0, None)
        unit = self.full_well if self.full_well > 0 else 1.0
        n = int(self.frames)
        total = read_frames(s * unit / n, frames=n, full_well=unit,
                            read_noise=self.read_noise_e, adc_bits=int(self.bit_depth),
                            rng=rng, shot=self.full_well > 0)
        return total / unit

    def capture(self, radiance, rng: np.random.Generator) -> np.ndarray:
        """Captured image in radiance units [W/(sr·m²)], float32."""
        radiance = np.asarray(radiance, dtype=np.float64)
        if self.is_ideal:
            return radiance.astype(np.float32)
        if not self.hdr_exposures:
            return (self._single(radiance * self.exposure, rng) / self.exposure).astype(np.float32)
        num = np.zeros_like(radiance)
        den = np.zeros_like(radiance)
        for e in sorted(self.hdr_exposures):
            t = e * self.exposure
            s = self._single(radiance * t, rng)
            w = (s < 0.95) & (s > 0.0) if self.bit_depth else np.ones(s.shape, bool)
            num += np.where(w, s * t, 0.0)  # weight ∝ exposure: least relative noise
            den += np.where(w, t * t, 0.0)
        shortest = min(self.hdr_exposures) * self.exposure
        fallback = self._single(radiance * shortest, rng) / shortest
        out = np.where(den > 0, num / np.where(den > 0, den, 1.0), fallback)
        return out.astype(np.float32)


@dataclasses.dataclass(frozen=True)
class ProjectorModel:
    """Projector transfer: native y = x^γ_true, driven with the linearised
    x = L^(1/γ) for the *assumed* γ (the paper linearised with a colorimeter), optionally
    quantised to ``bits`` per pixel. ``true_gamma`` (default: = ``gamma``) models a
    linearisation error: the emitted radiance is then q(L^(1/γ))^γ_true. With bits = 0 and
    no mismatch the emitted radiance equals the requested one exactly."""

    gamma: float = 1.0
    bits: int = 0
    true_gamma: float | None = None

    def __post_init__(self):
        import math
        for name in ("gamma", "true_gamma"):
            v = getattr(self, name)
            if v is None and name == "true_gamma":
                continue
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0.1 <= v <= 10):
                raise InputError(f"projector {name} must be in [0.1, 10], got {v!r}")
        if not (isinstance(self.bits, (int, np.integer)) and 0 <= int(self.bits) <= 16):
            raise InputError(f"projector bits must be an integer in [0, 16], got {self.bits!r}")

    @property
    def is_ideal(self) -> bool:
        return self.bits == 0 and (self.true_gamma is None or self.true_gamma == self.gamma)

    def emitted(self, requested) -> np.ndarray:
        """Emitted relative radiance for requested values in [0, 1]."""
        L = np.clip(np.asarray(requested, dtype=np.float64), 0.0, 1.0)
        if self.is_ideal:
            return L.astype(np.float32)
        drive = L ** (1.0 / self.gamma)
        if self.bits:
            q = 2 ** int(self.bits) - 1
            drive = np.round(drive * q) / q
        true = self.gamma if self.true_gamma is None else self.true_gamma
        return (drive ** true).astype(np.float32)
