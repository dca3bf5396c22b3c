"""Hemispherical illumination patterns L(ω) (paper eqs. 6, 7, 14–16) and their rasters.

A *pattern* is a non-negative radiance function on the illuminable band
θ ∈ [θ_min, θ_max] of the hemisphere, in relative radiance units [W/(sr·m²)] (1 = the
projector's full output after calibration). Patterns here are linear combinations
``L(ω) = Σ_j w_j L_j(ω)`` of the rect basis (eq. 6), or the uniform pattern (L = 1 on the band).

Sampling of the basis directions ("regular" in the paper, Figure 2): *rings of equal solid
angle*. The band's solid angle Ω = 2π(cos θ_min − cos θ_max) is divided into cells of area
Ω/m; the band is cut into K = round((θ_max − θ_min)/√(Ω/m)) rings of equal width in θ, ring k
gets n_k directions in proportion to its solid angle (largest-remainder rounding, at least 1),
placed at the ring's solid-angle midpoint ``cos θ_k = (cos θ_lo + cos θ_hi)/2`` and evenly in
φ, odd rings offset by half a step. For m = 60 and θ_min ≈ 14.8° this gives rings of
8, 14, 18 and 20 directions.

Default cap diameter δ = 15°: the nearest neighbours of the m = 60 layout are ≥ 17.6° apart,
so caps do not overlap (every direction is lit by at most one basis pattern, as in the paper's
"impulse-like" Figure 2a) and every cap lies inside the band.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import scipy.sparse as sp

from ..errors import InputError
from .geometry import DeviceGeometry, direction

DEFAULT_M = 60
DEFAULT_DELTA_DEG = 15.0


# ---------------------------------------------------------------------------------------
# Basis
# ---------------------------------------------------------------------------------------
def ring_directions(m: int, theta_min: float, theta_max: float = math.pi / 2):
    """m directions on rings of equal solid angle over [θ_min, θ_max] [rad].

    Returns (theta, phi) arrays of shape (m,), ring by ring from the axis outward.
    """
    if not (isinstance(m, (int, np.integer)) and m >= 1):
        raise InputError(f"m (number of basis patterns) must be an integer >= 1, got {m!r}")
    if not (0 <= theta_min < theta_max <= math.pi):
        raise InputError(f"need 0 <= theta_min < theta_max <= pi, got {theta_min}, {theta_max}")
    band = 2 * math.pi * (math.cos(theta_min) - math.cos(theta_max))
    side = math.sqrt(band / m)
    k = max(1, min(m, round((theta_max - theta_min) / side)))
    edges = np.linspace(theta_min, theta_max, k + 1)
    omega = np.cos(edges[:-1]) - np.cos(edges[1:])
    quota = m * omega / omega.sum()
    n = np.maximum(1, np.floor(quota).astype(int))
    while n.sum() < m:
        n[np.argmax(quota - n)] += 1
    while n.sum() > m:
        n[np.argmax(np.where(n > 1, n - quota, -np.inf))] -= 1
    thetas, phis = [], []
    for ring, count in enumerate(n):
        t = math.acos(0.5 * (math.cos(edges[ring]) + math.cos(edges[ring + 1])))
        offset = 0.5 * (ring % 2)
        thetas += [t] * count
        phis += list(2 * math.pi * (np.arange(count) + offset) / count)
    return np.array(thetas), np.array(phis)


@dataclasses.dataclass(frozen=True, eq=False)
class BasisPatterns:
    """The rect basis {L_j}: caps of angular diameter δ around directions ω_j (eq. 6).

    Attributes
    ----------
    theta, phi:
        Cap centres [rad], shape (m,).
    delta:
        Angular diameter δ of every cap [rad].
    theta_min, theta_max:
        The illuminable band [rad]; patterns are zero outside it.
    """

    theta: np.ndarray
    phi: np.ndarray
    delta: float
    theta_min: float
    theta_max: float = math.pi / 2

    def __post_init__(self):
        th = np.asarray(self.theta, dtype=float)
        ph = np.asarray(self.phi, dtype=float)
        if th.ndim != 1 or th.shape != ph.shape or th.size == 0:
            raise InputError("theta and phi must be 1-D arrays of the same, non-zero length")
        if not (0 < self.delta < math.pi):
            raise InputError(f"delta (cap diameter) must be in (0, pi) [rad], got {self.delta!r}")
        object.__setattr__(self, "theta", th)
        object.__setattr__(self, "phi", ph)

    @classmethod
    def regular(cls, geometry: DeviceGeometry, *, m: int = DEFAULT_M,
                delta_deg: float = DEFAULT_DELTA_DEG) -> "BasisPatterns":
        """m caps on rings of equal solid angle over the device's band (module docstring)."""
        if not (isinstance(delta_deg, (int, float)) and 0 < delta_deg < 180):
            raise InputError(f"delta_deg must be in (0, 180) [deg], got {delta_deg!r}")
        th, ph = ring_directions(m, geometry.theta_min, min(geometry.theta_max, math.pi / 2))
        return cls(th, ph, math.radians(delta_deg), geometry.theta_min,
                   min(geometry.theta_max, math.pi / 2))

    @property
    def m(self) -> int:
        return int(self.theta.size)

    @property
    def centres(self) -> np.ndarray:
        """Unit vectors of the cap centres, shape (m, 3)."""
        return direction(self.theta, self.phi)

    @property
    def overlapping(self) -> bool:
        """Whether any two caps overlap (nearest centres closer than δ)."""
        c = self.centres
        cosang = np.clip(c @ c.T, -1, 1)
        np.fill_diagonal(cosang, -1)
        return bool(np.arccos(cosang.max()) < self.delta)

    def in_band(self, theta) -> np.ndarray:
        theta = np.asarray(theta)
        return (theta >= self.theta_min) & (theta <= self.theta_max)

    def membership(self, theta, phi) -> np.ndarray:
        """rect_j(ω) for every direction and cap (eq. 6, within the band): shape (..., m)."""
        u = direction(theta, phi)
        cosd = u @ self.centres.T
        inside = cosd >= math.cos(0.5 * self.delta)
        return inside & self.in_band(theta)[..., None]

    def evaluate(self, weights, theta, phi) -> np.ndarray:
        """L(ω) = Σ_j w_j L_j(ω) (eq. 14) at the given directions [W/(sr·m²)].

        ``weights`` of shape (m,) or (k, m); returns shape (...,) or (k, ...).
        """
        w = self.check_weights(weights)
        mem = self.membership(theta, phi).astype(float)
        return np.tensordot(w, mem, axes=([-1], [-1]))

    def check_weights(self, weights) -> np.ndarray:
        w = np.asarray(weights, dtype=float)
        if w.shape[-1:] != (self.m,) or w.ndim > 2:
            raise InputError(f"pattern weights must have shape (m,) or (k, m) with m = {self.m}, "
                             f"got {w.shape}")
        if not np.all(np.isfinite(w)):
            raise InputError("pattern weights must be finite")
        return w

    def max_radiance(self, weights) -> float:
        """max_ω L(ω) for a non-negative pattern [W/(sr·m²)].

        Exact (max weight) when caps do not overlap; otherwise evaluated at the cap centres and
        on a dense (20 000-point) Fibonacci sampling of the band.
        """
        w = self.check_weights(weights)
        if w.ndim != 1:
            raise InputError("max_radiance takes one pattern, shape (m,)")
        if np.any(w < 0):
            raise InputError("max_radiance is defined for non-negative patterns")
        if not self.overlapping:
            return float(w.max(initial=0.0))
        th, ph = fibonacci_band(20000, self.theta_min, self.theta_max)
        th = np.concatenate([th, self.theta])
        ph = np.concatenate([ph, self.phi])
        return float(self.evaluate(w, th, ph).max(initial=0.0))

    @classmethod
    def from_dict(cls, d: dict) -> "BasisPatterns":
        """The basis :meth:`to_dict` recorded (in a series' or a weights file's metadata)."""
        try:
            return cls(np.radians(d["theta_deg"]), np.radians(d["phi_deg"]),
                       math.radians(d["delta_deg"]), math.radians(d["theta_min_deg"]),
                       math.radians(d["theta_max_deg"]))
        except (KeyError, TypeError, ValueError):
            raise InputError("not a recorded basis (theta_deg, phi_deg, delta_deg, "
                             "theta_min_deg, theta_max_deg)") from None

    def to_dict(self) -> dict:
        return dict(theta_deg=np.degrees(self.theta).round(9).tolist(),
                    phi_deg=np.degrees(self.phi).round(9).tolist(),
                    delta_deg=math.degrees(self.delta),
                    theta_min_deg=math.degrees(self.theta_min),
                    theta_max_deg=math.degrees(self.theta_max))


def fibonacci_band(n: int, theta_min: float, theta_max: float):
    """n near-uniform directions (equal solid angle) over the band, Fibonacci lattice."""
    i = np.arange(n) + 0.5
    z = math.cos(theta_min) - i / n * (math.cos(theta_min) - math.cos(theta_max))
    phi = (i * math.pi * (3 - math.sqrt(5))) % (2 * math.pi)
    return np.arccos(z), phi


# ---------------------------------------------------------------------------------------
# Patterns and the ± split (eqs. 14-16)
# ---------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True, eq=False)
class Pattern:
    """One emittable pattern: non-negative weights over the basis, max radiance ≤ 1.

    ``weights=None`` is the uniform pattern: L = 1 on the whole band (not a sum of caps).
    """

    name: str
    weights: np.ndarray | None = None

    def __post_init__(self):
        if self.weights is not None:
            w = np.asarray(self.weights, dtype=float)
            if w.ndim != 1 or not np.all(np.isfinite(w)):
                raise InputError(f"pattern {self.name!r}: weights must be a finite 1-D array")
            if np.any(w < 0):
                raise InputError(f"pattern {self.name!r}: an emitted pattern cannot have "
                                 "negative radiance; split it with split_pattern()")
            object.__setattr__(self, "weights", w)

    @property
    def is_uniform(self) -> bool:
        return self.weights is None

    def to_dict(self) -> dict:
        return {"name": self.name,
                "weights": None if self.weights is None else self.weights.tolist()}


def uniform_pattern() -> Pattern:
    return Pattern("uniform", None)


def basis_series(basis: BasisPatterns) -> list[Pattern]:
    """The m basis patterns L_j with unit radiance, in order."""
    return [Pattern(f"basis_{j:03d}", np.eye(basis.m)[j]) for j in range(basis.m)]


@dataclasses.dataclass(frozen=True, eq=False)
class PatternPair:
    """A signed linear pattern L = L⁺ − L⁻ as two emittable parts (eqs. 15–16).

    ``positive`` and ``negative`` are scaled so that their peak radiance is 1 (the projector
    range [0, 1]); the optical score is ``scale_pos·g(L⁺) − scale_neg·g(L⁻)``, which equals
    the image-space score Σ_j w_j g_j (eqs. 11–13) by linearity. A part that is identically
    zero has scale 0 and need not be captured.
    """

    name: str
    weights: np.ndarray
    positive: Pattern
    negative: Pattern
    scale_pos: float
    scale_neg: float

    @property
    def patterns(self) -> list[Pattern]:
        """The parts that must be captured (non-zero ones)."""
        out = []
        if self.scale_pos > 0:
            out.append(self.positive)
        if self.scale_neg > 0:
            out.append(self.negative)
        return out

    @property
    def n_images(self) -> int:
        return len(self.patterns)

    def combine(self, images: dict) -> np.ndarray:
        """Optical score image from the captured parts, ``{pattern name: image}``."""
        out = 0.0
        if self.scale_pos > 0:
            out = out + self.scale_pos * np.asarray(images[self.positive.name], dtype=float)
        if self.scale_neg > 0:
            out = out - self.scale_neg * np.asarray(images[self.negative.name], dtype=float)
        return np.asarray(out, dtype=float)


def split_pattern(weights, basis: BasisPatterns, *, name: str = "pattern") -> PatternPair:
    """Split w into w⁺, w⁻ (eq. 16) and scale each part into the projector range [0, 1]."""
    w = basis.check_weights(weights)
    if w.ndim != 1:
        raise InputError("split_pattern takes one loading vector of shape (m,)")
    wp = np.where(w >= 0, w, 0.0)
    wn = np.where(w >= 0, 0.0, -w)
    sp_ = basis.max_radiance(wp)
    sn = basis.max_radiance(wn)
    pos = Pattern(f"{name}+", wp / sp_ if sp_ > 0 else wp)
    neg = Pattern(f"{name}-", wn / sn if sn > 0 else wn)
    return PatternPair(name, w, pos, neg, sp_, sn)


# ---------------------------------------------------------------------------------------
# Rasters: exact cap coverage per cell, supersampled at the cap and band edges
# ---------------------------------------------------------------------------------------
class _CoverageRaster:
    """Cells (texels or pixels) with their centre directions; coverage of every cap.

    Subclasses provide ``_centres()`` → (theta, phi, radius) per cell and
    ``_subsamples(idx, s)`` → (theta, phi) of shape (len(idx), s·s), equal-weight stratified
    samples of the cell (equal solid angle for the envmap, equal area for the projector).
    A cell is *certain* for a cap when its whole extent (a disk of angular ``radius``) lies
    inside or outside; otherwise its coverage is the fraction of its s×s subsamples inside
    both the cap and the band.
    """

    shape: tuple[int, int]

    def __init__(self, basis: BasisPatterns, *, supersample: int = 16):
        if not (isinstance(supersample, int) and supersample >= 1):
            raise InputError(f"supersample must be an integer >= 1, got {supersample!r}")
        self.basis = basis
        self.supersample = supersample
        theta, phi, radius = self._centres()
        self.band = self._band_coverage(theta, radius)
        self.matrix = self._cap_coverage(theta, phi, radius)  # (cells, m) sparse

    def _band_coverage(self, theta, radius):
        b = self.basis
        band = b.in_band(theta).astype(float)
        edge = np.flatnonzero((np.abs(theta - b.theta_min) < radius) |
                              (np.abs(theta - b.theta_max) < radius))
        if edge.size:
            th, _ = self._subsamples(edge, self.supersample)
            band[edge] = b.in_band(th).mean(axis=1)
        return band

    def _cap_coverage(self, theta, phi, radius):
        b = self.basis
        u = direction(theta, phi)
        half = 0.5 * b.delta
        rows, cols, vals = [], [], []
        # cells farther than half + radius from a cap's centre are neither inside nor on its
        # edge: a dot product rules them out (with a margin), arccos runs on the rest only
        near_cos = math.cos(min(half + float(np.max(radius)) + 1e-6, math.pi))
        for j, c in enumerate(b.centres):
            cand = np.flatnonzero(u @ c >= near_cos)
            d = np.arccos(np.clip(u[cand] @ c, -1.0, 1.0))
            rc = radius[cand]
            inside = cand[d + rc <= half]
            edge = cand[np.abs(d - half) < rc]
            vals_in = self.band[inside]
            if edge.size:
                th, ph = self._subsamples(edge, self.supersample)
                uu = direction(th, ph)
                hit = (uu @ c >= math.cos(half)) & b.in_band(th)
                vals_edge = hit.mean(axis=1)
            else:
                vals_edge = np.zeros(0)
            idx = np.concatenate([inside, edge])
            val = np.concatenate([vals_in, vals_edge])
            keep = val > 0
            rows.append(idx[keep])
            cols.append(np.full(keep.sum(), j))
            vals.append(val[keep])
        n = theta.size
        return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                             shape=(n, b.m))

    def image(self, pattern: Pattern) -> np.ndarray:
        """The raster of one pattern, shape ``self.shape``, float32, values in [0, max w]."""
        if pattern.is_uniform:
            flat = self.band
        else:
            flat = self.matrix @ self.basis.check_weights(pattern.weights)
        return np.asarray(flat, dtype=np.float32).reshape(self.shape)


class EnvmapRaster(_CoverageRaster):
    """Patterns as a Mitsuba ``envmap`` latitude-longitude bitmap (distant rung).

    Mitsuba's envmap (3.9) is +Y-up: texel (row i, column j) of an H×W bitmap is the point
    sample at local θ' = i·π/(H−1) and φ' = (j + ½)·2π/W, direction
    ``(sin θ' sin φ', cos θ', −sin θ' cos φ')`` in its frame, and radiance between samples is
    bilinear. :data:`ENVMAP_TO_WORLD` maps that frame onto ours (local +Y → +z,
    φ' = 0 → +x, φ' = 90° → +y), so θ' = θ and φ' = φ. Each texel holds the fraction of its
    cell [θ' ± Δθ/2] × [φ' ± Δφ/2] (in solid angle) lit by the pattern.
    """

    def __init__(self, basis: BasisPatterns, *, width: int = 512, supersample: int = 16):
        if not (isinstance(width, int) and width >= 8 and width % 2 == 0):
            raise InputError(f"envmap width must be an even integer >= 8, got {width!r}")
        self.shape = (width // 2 + 1, width)
        super().__init__(basis, supersample=supersample)

    def _steps(self):
        h, w = self.shape
        return math.pi / (h - 1), 2 * math.pi / w

    def _centres(self):
        h, w = self.shape
        dt, dp = self._steps()
        t = np.arange(h) * dt
        p = (np.arange(w) + 0.5) * dp
        T, P = np.meshgrid(t, p, indexing="ij")
        # angular half-diagonal of a cell, bounded with sin θ ≤ 1
        radius = np.full(T.size, 1.05 * math.hypot(0.5 * dt, 0.5 * dp))
        return T.ravel(), P.ravel(), radius

    def _subsamples(self, idx, s):
        h, w = self.shape
        dt, dp = self._steps()
        i, j = np.divmod(idx, w)
        lo = np.clip(i * dt - 0.5 * dt, 0, math.pi)
        hi = np.clip(i * dt + 0.5 * dt, 0, math.pi)
        g = (np.arange(s) + 0.5) / s
        # stratified in cos θ (equal solid angle) and in φ
        cz = np.cos(lo)[:, None] + g[None, :] * (np.cos(hi) - np.cos(lo))[:, None]
        th = np.arccos(np.clip(cz, -1, 1))
        ph = ((j + 0.5) * dp - 0.5 * dp)[:, None] + g[None, :] * dp
        th = np.repeat(th, s, axis=1)
        ph = np.tile(ph, (1, s))
        return th, ph

    def texel_directions(self) -> np.ndarray:
        """World directions of the texel samples, shape (H, W, 3)."""
        t, p, _ = self._centres()
        return direction(t, p).reshape(*self.shape, 3)

    def texel_solid_angles(self) -> np.ndarray:
        """Solid angle [sr] of each texel's cell, shape (H, W); they sum to 4π."""
        h, w = self.shape
        dt, dp = self._steps()
        t = np.arange(h) * dt
        lo = np.clip(t - 0.5 * dt, 0, math.pi)
        hi = np.clip(t + 0.5 * dt, 0, math.pi)
        return np.repeat(((np.cos(lo) - np.cos(hi)) * dp)[:, None], w, axis=1)


#: Affine 4×4 matrix taking Mitsuba's envmap frame to ours (see :class:`EnvmapRaster`).
ENVMAP_TO_WORLD = np.array([[0.0, 0.0, -1.0, 0.0],
                            [1.0, 0.0, 0.0, 0.0],
                            [0.0, 1.0, 0.0, 0.0],
                            [0.0, 0.0, 0.0, 1.0]])


class ProjectorRaster(_CoverageRaster):
    """Patterns as a projector image in the lens plane, through Φ (eq. 5).

    The image covers the square [−R, R]² of the projector image plane (the x–y plane, axial
    rays), R = the mirror's rim radius [mm], at ``resolution``² pixels; row r is at
    y = −R + (r + ½)·2R/N, column c at x = −R + (c + ½)·2R/N (rows along +y, columns along
    +x). A pixel at (x, y) = (ρ cos φ, ρ sin φ) carries the radiance of direction
    Φ⁻¹(ρ, φ) = (2·atan(ρ/2f), φ): radiance is preserved along the ray, so no Jacobian
    enters (power would scale with f²/cos⁴(θ/2), :func:`geometry.projection_jacobian`).
    Each pixel holds the area fraction of its square lit by the pattern.
    """

    def __init__(self, basis: BasisPatterns, geometry: DeviceGeometry, *, resolution: int = 512,
                 supersample: int = 8):
        if not (isinstance(resolution, int) and resolution >= 2):
            raise InputError(f"projector resolution must be an integer >= 2, got {resolution!r}")
        self.geometry = geometry
        self.shape = (resolution, resolution)
        self.half_width_mm = geometry.rim_radius_mm
        super().__init__(basis, supersample=supersample)

    @property
    def pixel_mm(self) -> float:
        return 2 * self.half_width_mm / self.shape[0]

    def _xy_to_dir(self, x, y):
        rho = np.hypot(x, y)
        theta, _ = self.geometry.phi_inverse(rho, 0.0)
        return theta, np.arctan2(y, x) % (2 * math.pi)

    def _centres(self):
        n = self.shape[0]
        c = -self.half_width_mm + (np.arange(n) + 0.5) * self.pixel_mm
        Y, X = np.meshgrid(c, c, indexing="ij")
        theta, phi = self._xy_to_dir(X.ravel(), Y.ravel())
        f = self.geometry.focal_length_mm
        # angular radius: half-diagonal [mm] × max dθ/dρ = 1/f (at ρ = 0) — conservative
        radius = np.full(theta.shape, 1.05 * math.sqrt(0.5) * self.pixel_mm / f)
        return theta, phi, radius

    def _subsamples(self, idx, s):
        n = self.shape[0]
        r, c = np.divmod(idx, n)
        g = (np.arange(s) + 0.5) / s
        x0 = -self.half_width_mm + c * self.pixel_mm
        y0 = -self.half_width_mm + r * self.pixel_mm
        xs = x0[:, None] + g[None, :] * self.pixel_mm
        ys = y0[:, None] + g[None, :] * self.pixel_mm
        X = np.repeat(xs, s, axis=1)
        Y = np.tile(ys, (1, s))
        return self._xy_to_dir(X, Y)
