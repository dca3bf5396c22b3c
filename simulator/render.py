"""Rendering: images of a scene under patterns, and illumination series (eq. 9).

``Renderer.render(patterns)`` returns one image channel per pattern from a single call; this
implementation swaps patterns through ``mi.traverse`` and renders each (the one-pass
reflectance-field renderer is a later rung). Images are radiance at the camera in relative
units [W/(sr·m²)]: linear response, no noise, no tone mapping.

Determinism: the Mitsuba seed of a pattern is derived from ``(seed, pattern name)``, so the
same pattern rendered twice with the same seed gives the same image, and different patterns
get independent noise.
"""
from __future__ import annotations

import dataclasses
import time
import zlib
from typing import Callable, Sequence

import numpy as np

from .patterns import Pattern
from .runtime import dr, mi


def check_spp_seed(spp, seed) -> None:
    """Validate the sample count and seed that every renderer takes."""
    if not (isinstance(spp, int) and spp >= 1):
        raise ValueError(f"spp must be an integer >= 1, got {spp!r}")
    if not (isinstance(seed, int) and seed >= 0):
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")


def pattern_seed(seed: int, name: str) -> int:
    """The 32-bit Mitsuba seed for one pattern of a render with ``seed``."""
    return (int(seed) * 0x9E3779B1 + zlib.crc32(name.encode())) % (2 ** 32)


def render_patterns(renderer, patterns: Sequence[Pattern],
                    progress: Callable[[int], None] | None = None) -> np.ndarray:
    """``renderer.render_one`` for each pattern (names unique), stacked (k, H, W) float32."""
    patterns = list(patterns)
    names = [p.name for p in patterns]
    if len(set(names)) != len(names):
        raise ValueError("pattern names must be unique within one render call")
    n = renderer.scene.resolution
    out = np.empty((len(patterns), n, n), np.float32)
    for i, p in enumerate(patterns):
        out[i] = renderer.render_one(p)
        if progress is not None:
            progress(1)
    return out


@dataclasses.dataclass
class RenderStats:
    images: int = 0
    seconds: float = 0.0


class Renderer:
    """Renders images of a scene wrapper (e.g. :class:`simulator.scene.DistantScene`).

    Parameters
    ----------
    scene:
        The scene wrapper; it must have ``set_pattern(pattern)`` and ``.scene``.
    spp:
        Samples per pixel (>= 1).
    seed:
        Base seed (>= 0).
    emitter_samples:
        ``None``: the scene's own integrator (``path``; ``ptracer`` for a
        :class:`simulator.scene.DeviceScene`, where spp counts light paths per pixel). An integer N: Mitsuba's ``direct``
        integrator (direct illumination only) with N emitter samples and one BSDF sample per
        camera sample, combined by MIS. Light sampling dominates the noise under cap patterns,
        so N > 1 buys noise more cheaply than spp (≈ 2× faster at equal noise on the PCB).
        Interreflection on the PCB is ≤ 0.6 % of the substrate's radiance under uniform light
        (0.1 % on the metals), which direct-only rendering leaves out.
    """

    def __init__(self, scene, *, spp: int = 64, seed: int = 0, emitter_samples: int | None = None):
        check_spp_seed(spp, seed)
        self.scene = scene
        self.spp = spp
        self.seed = seed
        self.emitter_samples = emitter_samples
        self.integrator = None
        if emitter_samples is not None:
            if getattr(scene, "rung", "distant") != "distant":
                raise ValueError("emitter_samples (Mitsuba's direct integrator) applies to the "
                                 "distant rung; the device rungs are light-traced")
            if not (isinstance(emitter_samples, int) and emitter_samples >= 1):
                raise ValueError(f"emitter_samples must be an integer >= 1, got {emitter_samples!r}")
            self.integrator = mi.load_dict({"type": "direct", "emitter_samples": emitter_samples,
                                            "bsdf_samples": 1, "hide_emitters": True})
        self.stats = RenderStats()

    def render_one(self, pattern: Pattern) -> np.ndarray:
        """Image (H, W) float32 of the scene under one pattern."""
        t0 = time.perf_counter()
        self.scene.set_pattern(pattern)
        img = mi.render(self.scene.scene, integrator=self.integrator, spp=self.spp,
                        seed=pattern_seed(self.seed, pattern.name))
        out = np.array(img, dtype=np.float32)[..., 0]
        dr.sync_thread()
        self.stats.images += 1
        self.stats.seconds += time.perf_counter() - t0
        return out

    def render(self, patterns: Sequence[Pattern],
               progress: Callable[[int], None] | None = None) -> np.ndarray:
        """Images under each pattern, stacked (k, H, W) float32. ``progress(1)`` per image."""
        return render_patterns(self, patterns, progress)

    def describe(self) -> dict:
        integ = f"scene's {self.scene.describe()['integrator']}" if self.integrator is None else (
            f"direct (emitter_samples={self.emitter_samples}, bsdf_samples=1)")
        return {"spp": self.spp, "seed": self.seed, "integrator": integ, "variant": mi.variant(),
                "mitsuba": mi.__version__, "drjit": dr.__version__}
