"""Sample streams keyed by the *global* sample index, and the sampling helpers every
integrator of :mod:`catadioptric.simulator.rendering.integrators` shares.

Random numbers
--------------
The camera sample s ∈ [0, spp) of film pixel p (index ``y·W + x`` over the whole film, crop
or not) gets its own PCG32 stream, seeded by hashing (seed, s, p) with TEA
(:func:`mi.sample_tea_32`; PCG32 streams that differ only in ``initseq`` are strongly
correlated, so the state itself is hashed). Nothing depends on how the image is cut into
blocks, on which thread runs a sample, or on a crop window: a pixel's samples are the same
in every render with the same seed and spp.

Each call to :meth:`SampleStream.next_1d` or ``next_2d`` is one *dimension* of the sample
(counted in program order, which is the same for every block). A *stratified* stream (the
sensor's sampler is ``stratified``, ``multijitter``, ``orthogonal`` or ``ldsampler``)
stratifies every dimension over the pixel's spp samples as Mitsuba's ``multijitter`` sampler
does — correlated multi-jittered sampling (Kensler, "Correlated Multi-Jittered Sampling",
Pixar technical memo 13-01, 2013): the samples are shuffled by a random permutation per pixel
and dimension (:func:`mi.permute_kensler`, seeded by a hash of (seed, pixel) plus the
dimension), a 1-D dimension takes one of spp equal cells, and a 2-D dimension one cell of an
m×n grid (m·n = spp, the factor pair closest to square) *and* one of spp strata along each
axis. Unlike ``multijitter``, spp is used as given (no rounding to a grid). An *independent*
stream (``independent`` sampler) returns the plain PCG32 numbers.

Shared sampling helpers: :func:`chord_sample_cap` (a spherical cap, chord sampling),
:func:`cap_chord_pdf`, :func:`disk_sample`, :func:`power_heuristic`.
"""
from __future__ import annotations

import math
import zlib

from ...errors import InputError
from ...runtime import dr, mi

STRATIFIED_SAMPLERS = ("StratifiedSampler", "MultijitterSampler", "OrthogonalSampler",
                       "LowDiscrepancySampler")
INDEPENDENT_SAMPLERS = ("IndependentSampler",)


def sampler_kind(sampler) -> str:
    """``"stratified"`` or ``"independent"`` for a Mitsuba sampler (raises for others)."""
    name = sampler.class_name() if hasattr(sampler, "class_name") else type(sampler).__name__
    if name in STRATIFIED_SAMPLERS:
        return "stratified"
    if name in INDEPENDENT_SAMPLERS:
        return "independent"
    raise InputError(f"sampler {name!r} is not supported by the catadioptric integrators; use "
                     "'independent' or a stratified one (stratified, multijitter, orthogonal)")


def _mix(*values: int) -> int:
    """A 32-bit hash of small integers (the stream keys)."""
    return zlib.crc32(":".join(str(int(v)) for v in values).encode()) & 0xFFFFFFFF


def grid_shape(n: int) -> tuple[int, int]:
    """The factor pair (m, k), m·k = n, m ≤ k, closest to square (the 2-D strata)."""
    m = int(math.isqrt(n))
    while n % m:
        m -= 1
    return m, n // m


class SampleStream:
    """The random numbers of a wavefront of camera samples (module docstring).

    Parameters
    ----------
    pixel:
        Global film pixel index of each sample (``mi.UInt32``).
    s:
        Index of each sample within its pixel, in [0, spp) (``mi.UInt32``).
    spp:
        Samples per pixel.
    seed:
        The render seed (an integer).
    stratified:
        Latin-hypercube stratification of every dimension over a pixel's samples.
    """

    def __init__(self, pixel, s, *, spp: int, seed: int, stratified: bool):
        self.pixel, self.s, self.spp, self.seed = pixel, s, int(spp), int(seed)
        self.stratified = bool(stratified) and self.spp > 1
        self.dim = 0
        # the seed is opaque: a literal would be baked into the kernels, and every pattern
        # of a per-pattern series (each with its own seed) would compile them anew
        key = mi.UInt32(_mix(0x5EED, self.seed))
        dr.make_opaque(key)
        w, _ = mi.sample_tea_32(key, s)
        v0, v1 = mi.sample_tea_32(pixel, w)
        # seed() rather than the constructor, which adds arange(size) to the state and the
        # increment and so would tie a sample's stream to its place in the wavefront
        self.rng = mi.PCG32(size=dr.width(pixel))
        self.rng.seed(initstate=mi.UInt64(v0) | (mi.UInt64(v1) << 32),
                      initseq=mi.UInt64(0xDA3E39CB94B95BDB))
        if self.stratified:
            pkey = mi.UInt32(_mix(0xD1, self.seed))
            dr.make_opaque(pkey)
            self.perm_seed, _ = mi.sample_tea_32(pixel, pkey)
            self.grid = grid_shape(self.spp)

    def _seed(self):
        """The permutation seed of the current dimension (opaque: one kernel serves every
        dimension with the same code, e.g. every cap)."""
        d = mi.UInt32(self.dim)
        dr.make_opaque(d)
        self.dim += 1
        return self.perm_seed + d

    def next_1d(self):
        """One uniform number per sample (``mi.Float``): the next dimension."""
        if not self.stratified:
            self.dim += 1
            return self.rng.next_float32()
        p = mi.permute_kensler(self.s, self.spp, self._seed())
        return (mi.Float(p) + self.rng.next_float32()) / self.spp

    def next_2d(self):
        """Two uniform numbers per sample (``mi.Point2f``): the next 2-D dimension."""
        if not self.stratified:
            self.dim += 1
            return mi.Point2f(self.rng.next_float32(), self.rng.next_float32())
        ps = self._seed()
        mx, my = self.grid
        p = mi.permute_kensler(self.s, self.spp, ps)
        y = p // mx
        x = p - y * mx
        sx = mi.permute_kensler(x, mx, ps * 0x68BC21EB)
        sy = mi.permute_kensler(y, my, ps * 0x02E5BE93)
        jx, jy = self.rng.next_float32(), self.rng.next_float32()
        return mi.Point2f((mi.Float(x) + (mi.Float(sy) + jx) / my) / mx,
                          (mi.Float(y) + (mi.Float(sx) + jy) / mx) / my)

    def gathered(self, i, skip):
        """The streams of lanes that go on with camera sample ``i``'s stream (per lane) as
        if it had drawn ``skip`` (per lane, ``mi.UInt32``) 2-D dimensions more first: its
        PCG32 advanced by 2·skip numbers and its dimensions' permutations by skip — the
        numbers the sample itself would draw there. A wide kernel's lane (camera sample,
        cap j) thus draws what the one-cap-at-a-time loop draws for cap j."""
        v = object.__new__(SampleStream)
        v.spp, v.seed, v.stratified, v.dim = self.spp, self.seed, self.stratified, self.dim
        v.pixel = dr.gather(mi.UInt32, self.pixel, i)
        v.s = dr.gather(mi.UInt32, self.s, i)
        v.rng = dr.gather(mi.PCG32, self.rng, i) + mi.Int64(2 * skip)
        if self.stratified:
            v.perm_seed = dr.gather(mi.UInt32, self.perm_seed, i) + skip
            v.grid = self.grid
        return v

    def pixel_offset(self):
        """The position in the pixel [0, 1)² of every sample (a 2-D dimension)."""
        return self.next_2d()

    def state(self):
        """What must be evaluated together with a channel (the PCG32 state)."""
        return self.rng


def make_stream_sampler():
    """A ``mi.Sampler`` that draws from a :class:`SampleStream`: it lets Mitsuba's own C++
    integrators (``direct``, ``path``) take the layer's global-index samples. Registered as
    ``catadioptric_stream``; :class:`catadioptric.simulator.rendering.integrators.deterministic` sets its stream."""

    class StreamSampler(mi.Sampler):
        def __init__(self, props=None):
            super().__init__(props if props is not None else mi.Properties())
            self.stream: SampleStream | None = None

        def next_1d(self, active=True):
            return self.stream.next_1d()

        def next_2d(self, active=True):
            return self.stream.next_2d()

        def seed(self, seed, wavefront_size=0):
            pass  # the stream is set by the integrator

        def clone(self):
            return self

        def to_string(self):
            return "StreamSampler[global-index streams]"

    return StreamSampler


# ---------------------------------------------------------------------------------------
# Shared sampling helpers
# ---------------------------------------------------------------------------------------
def power_heuristic(pdf_a, pdf_b):
    """MIS weight of a sample from technique a, with technique b as the other: a²/(a² + b²)."""
    a2, b2 = pdf_a * pdf_a, pdf_b * pdf_b
    return dr.select(a2 + b2 > 0, a2 / (a2 + b2), 0.0)


def cap_half_chord(cz, cos_half_delta, cos_tc, sin_tc):
    """Half-width Δ(z) [rad] in φ of a cap (centre polar angle θ_c, angular radius δ/2) at
    the height z = cos θ: cos Δ = (cos(δ/2) − z·cos θ_c)/(sin θ·sin θ_c)."""
    sz = dr.safe_sqrt(1.0 - cz * cz)
    cos_half = (cos_half_delta - cz * cos_tc) / dr.maximum(sz * sin_tc, 1e-12)
    return dr.safe_acos(dr.clip(cos_half, -1.0, 1.0)), sz


def chord_sample_cap(u, *, z_lo, z_span, phi0, cos_half_delta, cos_tc, sin_tc):
    """*Chord sampling* of a spherical cap: z = cos θ uniform over the cap's range
    [z_lo, z_lo + z_span], then φ uniform over the cap's chord at that z, φ0 ± Δ(z).

    Returns ``(direction, pdf, ok)`` with the density per solid angle
    p = 1/(z_span·2Δ(z)) [1/sr]: no sample falls outside the cap, and one dimension follows
    cos θ, along which the integrands here vary most."""
    cz = z_lo + u.x * z_span
    half, sz = cap_half_chord(cz, cos_half_delta, cos_tc, sin_tc)
    sp, cp = dr.sincos(phi0 + (2.0 * u.y - 1.0) * half)
    d = mi.Vector3f(sz * cp, sz * sp, cz)
    pdf = 1.0 / dr.maximum(z_span * 2.0 * half, 1e-20)
    return d, pdf, half > 0


def cap_chord_pdf(d, *, z_span, cos_half_delta, cos_tc, sin_tc):
    """Chord-sampling density [1/sr] of :func:`chord_sample_cap` at direction ``d`` (inside
    the cap)."""
    half, _ = cap_half_chord(d.z, cos_half_delta, cos_tc, sin_tc)
    return 1.0 / dr.maximum(z_span * 2.0 * half, 1e-20)


def disk_sample(u, cx, cy, radius):
    """A point uniform over a disk (concentric map) [mm]; density 1/(π r²)."""
    q = mi.warp.square_to_uniform_disk_concentric(u)
    return cx + radius * q.x, cy + radius * q.y
