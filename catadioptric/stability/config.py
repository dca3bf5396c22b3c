"""The settings of ``catadioptric stability`` (:mod:`catadioptric.stability`): the grids and sizes of
the maps a–g, validated at the boundary. Light to import (NumPy-free): a bad flag is
reported before the renderer and scikit-learn load."""
from __future__ import annotations

import dataclasses
import math

from catadioptric.simulator.errors import InputError

MAPS = "abcdefg"


@dataclasses.dataclass(frozen=True)
class StabilityConfig:
    """Grids and sizes of the maps (``quick``: coarse grids for tests)."""

    maps: str = MAPS
    read_noise: tuple = (0.5, 2.0, 8.0, 32.0, 128.0)  # [e⁻ RMS]
    full_well: tuple = (1e3, 1e4, 1e5)  # [e⁻]
    budget: float = 60.0  # total exposure [t_FW]: the basis series' 60 well-filling frames
    draws: int = 20
    bits: tuple = (4, 5, 6, 7, 8, 10, 12)
    gamma: float = 2.2
    gamma_mismatch: tuple = (-0.10, -0.05, -0.02, 0.0, 0.02, 0.05, 0.10)
    focal_lengths: tuple = (35.0, 50.0, 75.0)
    alphas: tuple = (0.1, 0.2, 0.3)
    radii_mm: tuple = (2.0, 4.0, 6.0, 8.0)
    displacements_mm: tuple = (0.0, 3.0, 6.0)
    train_per_class: tuple = (5, 10, 20, 50, 100, 500, 0)  # 0: all
    shrinkage: tuple = (0.0, 1e-3, 1e-2, 0.1, 0.3, 1.0)
    duplicates: tuple = (0, 5, 20)
    basis_configs: tuple = ((60, 8.0), (60, 12.0), (60, 15.0), (60, 20.0), (60, 25.0),
                            (60, 30.0), (30, 15.0), (120, 15.0))
    kmeans_init: tuple = (1, 2, 4, 10)
    kmeans_seeds: int = 20
    imbalance: tuple = (1.0, 3.0, 10.0, 30.0, 100.0)
    resolution: int = 96
    series_spp: int | None = None  # None: the scene file's [render] series_spp
    optical_spp: int | None = None  # None: the scene file's [render] optical_spp
    device_resolution: int = 48
    device_spp: int = 256
    basis_resolution: int = 48
    basis_spp: int = 128
    seed: int = 1
    fda_shrinkage: float = 0.3  # γ of every map's FDA except where (d) varies it

    @classmethod
    def quick(cls, **kw) -> "StabilityConfig":
        return cls(**{**dict(
            read_noise=(1.0, 16.0, 256.0), full_well=(1e3, 1e5), draws=20,
            bits=(4, 6, 8, 12), gamma_mismatch=(-0.1, 0.0, 0.1), focal_lengths=(35.0, 75.0),
            alphas=(0.2,), radii_mm=(3.0, 7.0), displacements_mm=(0.0, 4.0),
            train_per_class=(5, 20, 0), shrinkage=(0.0, 0.3, 1.0), duplicates=(0, 10),
            basis_configs=((30, 12.0), (30, 25.0)), kmeans_init=(1, 4), kmeans_seeds=5,
            imbalance=(1.0, 30.0), resolution=32, series_spp=256, optical_spp=64,
            device_resolution=32, device_spp=16, basis_resolution=24, basis_spp=32), **kw})

    def check(self) -> "StabilityConfig":
        bad = set(self.maps) - set(MAPS)
        if not self.maps or bad:
            raise InputError(f"--maps: unknown map(s) {sorted(bad) or '(none given)'}; the "
                             f"maps are {', '.join(MAPS)}")
        for name in ("read_noise", "full_well", "bits", "gamma_mismatch", "focal_lengths",
                     "alphas", "radii_mm", "displacements_mm", "train_per_class", "shrinkage",
                     "basis_configs", "kmeans_init", "imbalance"):
            v = getattr(self, name)
            if len(v) == 0:
                raise InputError(f"{name}: the grid has no points")
        for v in self.read_noise:
            _finite(v, "read_noise", lo=0.0)
        for v in self.full_well:
            _finite(v, "full_well", lo=1.0)
        for b in self.bits:
            if not (isinstance(b, int) and 1 <= b <= 16):
                raise InputError(f"bits: {b!r} is outside 1–16")
        for g in self.gamma_mismatch:
            _finite(g, "gamma_mismatch", lo=-0.5, hi=0.5)
        if self.draws < 20:
            raise InputError(f"draws: {self.draws} < 20 camera-noise draws")
        if not (math.isfinite(self.fda_shrinkage) and 0.0 <= self.fda_shrinkage <= 1.0):
            raise InputError(f"--fda-shrinkage: γ = {self.fda_shrinkage!r} is outside [0, 1]")
        for name in ("budget",):
            _finite(getattr(self, name), name, lo=1e-9)
        for a in self.alphas:
            _finite(a, "alphas", lo=0.001, hi=1.0)
        for f in self.focal_lengths:
            _finite(f, "focal_lengths", lo=1.0)
        for m, d in self.basis_configs:
            if not (isinstance(m, int) and m >= 2):
                raise InputError(f"basis_configs: m = {m!r} must be an integer >= 2")
            _finite(d, "basis_configs δ", lo=1e-3, hi=179.0)
        for r in self.imbalance:
            _finite(r, "imbalance", lo=1.0)
        return self


def _finite(v, name, lo=None, hi=None):
    if not (isinstance(v, (int, float)) and math.isfinite(v)
            and (lo is None or v >= lo) and (hi is None or v <= hi)):
        rng = f" in [{lo}, {hi}]" if hi is not None else (f" >= {lo}" if lo is not None else "")
        raise InputError(f"{name}: {v!r} must be a finite number{rng}")
