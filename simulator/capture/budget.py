"""Captures at a fixed photon budget: what a series of camera frames costs and what noise it
carries (the model behind the stability maps, ``catadioptric stability``).

A *capture* shows one pattern and records one image. Every method is charged the same
total exposure time T (the *budget*), split equally over its captures: one capture for the
uniform pattern, two for a ± pair, m for the basis series. Time is counted in units of
t_FW, the exposure in which the *reference* pixel (radiance R_ref, e.g. the scene's 99th
percentile under the uniform pattern at full projector output) collects a full well of
electrons; a budget of B means T = B·t_FW.

A pixel of radiance R exposed for t collects on average e = FW·(R/R_ref)·(t/t_FW)
electrons. When e would exceed the full well FW at the brightest pixel of a capture, the
capture is split into n equal frames that each stay below it (averaging, the simplest HDR
strategy: every frame adds its own read noise). Each frame: Poisson shot noise on the
electrons, Gaussian read noise σ_r [e⁻], quantisation by an ADC of ``adc_bits`` over the
full well above a black level of 6 σ_r (0 bits: none); the frames are summed and scaled back to radiance, so the estimate is
unbiased (up to quantisation) with variance

    Var(R̂) = (R_ref/FW)·(t_FW/t)·R + n·σ_r²·(R_ref·t_FW/(FW·t))² (+ quantisation)

(:func:`predicted_variance`): shot noise ∝ R/t, read noise ∝ n/t². This is the regime
analysis of multiplexed illumination: when read noise dominates, capturing a combination of
many sources at once beats capturing them one by one (Schechner, Nayar & Belhumeur,
"Multiplexing for optimal lighting", IEEE TPAMI 29(8), 2007); when shot noise dominates the
advantage shrinks, and the optimal multiplexing codes change (Ratner & Schechner,
"Illumination multiplexing within fundamental limits", CVPR 2007).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..errors import InputError


@dataclasses.dataclass(frozen=True)
class Sensor:
    """The camera sensor: full well [e⁻], read noise [e⁻ RMS per frame], ADC bits (0: none)."""

    full_well: float = 1e4
    read_noise: float = 4.0
    adc_bits: int = 12

    def __post_init__(self):
        if not (isinstance(self.full_well, (int, float)) and math.isfinite(self.full_well)
                and self.full_well >= 1):
            raise InputError(f"full_well must be a finite number >= 1 [e⁻], got "
                             f"{self.full_well!r}")
        if not (isinstance(self.read_noise, (int, float)) and math.isfinite(self.read_noise)
                and self.read_noise >= 0):
            raise InputError(f"read_noise must be a finite number >= 0 [e⁻], got "
                             f"{self.read_noise!r}")
        if not (isinstance(self.adc_bits, (int, np.integer)) and 0 <= self.adc_bits <= 24):
            raise InputError(f"adc_bits must be an integer in [0, 24], got {self.adc_bits!r}")


def frames_needed(peak: float, t: float, sensor: Sensor, r_ref: float) -> int:
    """Frames that keep the brightest pixel (radiance ``peak``) of a capture of exposure t
    [t_FW] below 95 % of the full well."""
    e = sensor.full_well * max(peak, 0.0) / r_ref * t
    return max(1, int(math.ceil(e / (0.95 * sensor.full_well))))


def read_frames(per_frame, *, frames: int, full_well: float, read_noise: float,
                adc_bits: int, rng, shape=None, shot: bool = True) -> np.ndarray:
    """The sum of ``frames`` equal frames, each collecting ``per_frame`` electrons on
    average (an array, ≥ 0): each frame Poisson shot noise (``shot``), Gaussian read noise σ_r = ``read_noise`` [e⁻ RMS], and an ADC
    of ``adc_bits`` (0: none) spanning [−black, FW] with a black level of 6 σ_r (as sensors
    offset their zero: the read noise of dark pixels stays unclipped, so the sum is unbiased
    up to quantisation). Returns the summed electrons, float64, of ``shape`` (default
    per_frame's shape; a leading axis of independent draws broadcasts). The one frame model
    of this package: :func:`capture` (the budget studies, ``design``) and
    :class:`~catadioptric.simulator.capture.camera.CameraModel` (``render``) both read
    their captures through it."""
    e = np.asarray(per_frame, dtype=np.float64)
    shape = e.shape if shape is None else tuple(shape)
    total = np.zeros(shape)
    step = full_well / (2 ** int(adc_bits) - 1) if adc_bits else 0.0
    black = 6.0 * read_noise
    for _ in range(int(frames)):
        f = (rng.poisson(np.broadcast_to(e, shape)).astype(np.float64) if shot
             else np.array(np.broadcast_to(e, shape), dtype=np.float64))
        if read_noise > 0:
            f += rng.normal(0.0, read_noise, shape)
        if step:
            f = np.round(np.clip(f, -black, full_well) / step) * step
        total += f
    return total


def capture(radiance, *, t: float, sensor: Sensor, r_ref: float, rng, draws: int = 1
            ) -> np.ndarray:
    """``draws`` independent noisy estimates of the radiance image from one capture of
    exposure ``t`` [t_FW], split into the frames its brightest pixel needs
    (:func:`frames_needed`), each read by :func:`read_frames`: shape
    (draws, *radiance.shape), in radiance units."""
    if not (t > 0 and math.isfinite(t)):
        raise InputError(f"exposure must be a finite number > 0, got {t!r}")
    R = np.clip(np.asarray(radiance, dtype=np.float64), 0.0, None)
    n = frames_needed(float(R.max(initial=0.0)), t, sensor, r_ref)
    total = read_frames(sensor.full_well * R / r_ref * (t / n), frames=n,
                        full_well=sensor.full_well, read_noise=sensor.read_noise,
                        adc_bits=sensor.adc_bits, rng=rng, shape=(draws,) + R.shape)
    return total * r_ref / (sensor.full_well * t)


def predicted_variance(radiance, *, t: float, sensor: Sensor, r_ref: float) -> np.ndarray:
    """The variance of :func:`capture`'s estimate (shot + read noise, quantisation as a
    uniform error of one step; radiance units squared)."""
    R = np.clip(np.asarray(radiance, dtype=np.float64), 0.0, None)
    n = frames_needed(float(R.max(initial=0.0)), t, sensor, r_ref)
    scale = r_ref / (sensor.full_well * t)  # radiance per electron of the summed frames
    var_e = sensor.full_well * R / r_ref * t + n * sensor.read_noise ** 2
    if sensor.adc_bits:
        var_e = var_e + n * (sensor.full_well / (2 ** sensor.adc_bits - 1)) ** 2 / 12
    return var_e * scale ** 2


def exposures(n_captures: int, budget: float) -> float:
    """Exposure of each of ``n_captures`` equal captures within ``budget`` [t_FW]."""
    if not (isinstance(n_captures, (int, np.integer)) and n_captures >= 1):
        raise InputError(f"captures must be an integer >= 1, got {n_captures!r}")
    if not (budget > 0 and math.isfinite(budget)):
        raise InputError(f"budget must be a finite number > 0, got {budget!r}")
    return budget / n_captures
