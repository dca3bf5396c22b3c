"""One-pass reflectance-field renderer: all m basis images of the distant rung in one pass.

Light transport is linear, so the m images g(L_j) of an illumination series can share their
camera rays. For every camera sample (box-filtered; positions stratified on an s×s grid in the pixel when spp = s²) the
integrator finds the first surface hit x, then for every cap j:

- *cap sampling*: K (``cap_samples``) directions ω per cap, *chord sampling*: z = cos θ
  uniform over the cap's range, φ uniform over the cap's chord at that z, density
  p_c = 1/((z_hi − z_lo)·2Δ(z)); Latin-hypercube stratified over the pixel's samples when
  spp is a power of two (each dimension on a random affine permutation per pixel and cap),
  plain random otherwise. One sample dimension follows cos θ, along which the integrand
  varies most;
- *BSDF sampling* (optional, off by default): one BSDF sample ω_b per camera sample, shared
  by all caps, pdf p_b;

both with a shadow ray, combined by the power heuristic. BSDF sampling buys nothing here:
the camera looks down the axis, so the specular lobes of the flat metals point back into the
mirror hole (θ < θ_min, never lit) and metals are lit through their lobe tails, which cap
sampling covers; measured on the PCB, MIS left the noise unchanged and cost 40 % more time. The estimate of channel j is

    g_j ≈ mean over samples of  f(ω)·cos/p_c · w_c(ω) · V(ω) · 1_band(ω)
                              + f(ω_b)·cos/p_b · w_b(ω_b) · V(ω_b) · 1_cap_j(ω_b) · 1_band(ω_b),

with w_c = p_c²/(p_c² + p_b²), w_b = p_b²/(p_b² + p_c²) — an unbiased estimate of
∫ R(ω, x) L_j(ω) dσ(ω) (eq. 2) for direct illumination (the PCB's interreflection is ≤ 0.6 %
of its radiance; :class:`simulator.render.Renderer` documents the measurement). Units as the
per-pattern renderer: radiance [W/(sr·m²)] for unit cap radiance.

The caps are exact (no envmap raster), the per-cap kernel is compiled once and launched m
times (cap parameters are opaque), and the image is processed in blocks of rows so that memory
stays bounded for any resolution.

The integrator is registered with Mitsuba as ``reflectance_field``; its ``render`` returns an
(H, W, m) tensor with one channel per basis pattern (``aov_names``).
"""
from __future__ import annotations

import math
import zlib

import numpy as np

from .patterns import BasisPatterns
from .runtime import dr, mi

#: Camera samples per block (bounds memory: a few hundred bytes per sample and channel).
BLOCK_SAMPLES = 1 << 21


def _power(a, b):
    a2, b2 = a * a, b * b
    return dr.select(a2 + b2 > 0, a2 / (a2 + b2), 0.0)


def render_in_blocks(render_block, scene, sensor, seed, spp, channels: int):
    """An (H, W, channels) tensor from ``render_block(scene, sensor, seed, spp, r0, r1, w, h)``
    over blocks of rows of at most :data:`BLOCK_SAMPLES` camera samples (bounded memory)."""
    if isinstance(sensor, int):
        sensor = scene.sensors()[sensor]
    spp = spp or sensor.sampler().sample_count()
    w, h = (int(v) for v in sensor.film().crop_size())
    out = np.zeros((h, w, channels), np.float32)
    rows = max(1, min(h, BLOCK_SAMPLES // max(1, w * spp)))
    for r0 in range(0, h, rows):
        r1 = min(h, r0 + rows)
        out[r0:r1] = render_block(scene, sensor, seed, spp, r0, r1, w, h)
    return mi.TensorXf(out)


def camera_samples(scene, sensor, seed, spp, r0, r1, w, h):
    """Camera samples of rows [r0, r1): box-filtered, positions on an s×s grid in the pixel
    when spp = s², first hits. Returns ``(si, ray, rng, pix, s_idx, valid, lhs)``; ``lhs``
    says whether spp is a power of two (then :func:`stratified_pair` permutes exactly)."""
    n_pix = (r1 - r0) * w
    n = n_pix * spp
    idx = dr.arange(mi.UInt32, n)
    pix = idx // spp
    s_idx = idx % spp
    # decorrelated per-sample streams: TEA-hash (seed, block, sample index) into the PCG32
    # state (PCG32 streams that differ only in `initseq` are strongly correlated)
    v0, v1 = mi.sample_tea_32(mi.UInt32(zlib.crc32(f"{seed}:{r0}".encode())), idx)
    rng = mi.PCG32(size=n, initstate=mi.UInt64(v0) | (mi.UInt64(v1) << 32))
    q = int(round(math.sqrt(spp)))
    square = q * q == spp
    lhs = spp & (spp - 1) == 0  # a power of two: odd multipliers permute the samples
    jx, jy = rng.next_float32(), rng.next_float32()
    if square:  # stratified pixel positions: an s×s grid in the pixel
        jx = (mi.Float(s_idx % q) + jx) / q
        jy = (mi.Float(s_idx // q) + jy) / q
    px = mi.Float(pix % w) + jx
    py = mi.Float(pix // w + r0) + jy
    ray, _ = sensor.sample_ray(0.0, 0.5, mi.Point2f(px / w, py / h), mi.Point2f(0.5))
    si = scene.ray_intersect(ray)
    valid = si.is_valid()
    dr.eval(si, valid, s_idx)
    return si, ray, rng, pix, s_idx, valid, lhs


def stratified_pair(rng, pix, s_idx, spp, lhs, tag: str):
    """Two uniform numbers per sample; Latin-hypercube stratified over a pixel's spp
    samples when ``lhs``.

    Stratified cells, permuted with a *random* affine permutation (a·s + r mod spp, a odd)
    per pixel and ``tag`` (cap, repetition, seed, block), one per dimension. A fixed pairing
    of pixel cell and direction cell would correlate the position in the pixel with the light
    direction and bias each pixel (measured: 0.6 % RMS on a textured plane); a uniform random
    permutation keeps each sample uniform and independent of its position.
    """
    key = mi.UInt32(zlib.crc32(tag.encode()))
    dr.make_opaque(key)
    u1, u2 = rng.next_float32(), rng.next_float32()
    if lhs:
        h1, h2 = mi.sample_tea_32(pix, key)
        c1 = ((h1 | 1) * s_idx + (h1 >> 16)) % spp
        c2 = ((h2 | 1) * s_idx + (h2 >> 16)) % spp
        u1 = (mi.Float(c1) + u1) / spp
        u2 = (mi.Float(c2) + u2) / spp
    return u1, u2


class ReflectanceFieldIntegrator(mi.SamplingIntegrator):
    """Mitsuba integrator returning the m basis images of the distant rung in one pass."""

    def __init__(self, props=None):
        super().__init__(props if props is not None else mi.Properties())
        self.basis: BasisPatterns | None = None
        self.bsdf_sampling = False
        self.cap_samples = 1

    def set_basis(self, basis: BasisPatterns, *, bsdf_sampling: bool = False,
                  cap_samples: int = 1):
        if not (isinstance(cap_samples, int) and cap_samples >= 1):
            raise ValueError(f"cap_samples must be an integer >= 1, got {cap_samples!r}")
        self.basis = basis
        self.bsdf_sampling = bool(bsdf_sampling)
        self.cap_samples = cap_samples
        return self

    def aov_names(self):
        return [] if self.basis is None else [f"basis_{j:03d}" for j in range(self.basis.m)]

    def to_string(self):
        return f"ReflectanceFieldIntegrator[m={0 if self.basis is None else self.basis.m}]"

    # -- rendering -------------------------------------------------------------------------
    def render(self, scene, sensor=0, seed=0, spp=0, develop=True, evaluate=True):
        if self.basis is None:
            raise RuntimeError("ReflectanceFieldIntegrator: call set_basis(basis) first")
        return render_in_blocks(self._render_block, scene, sensor, seed, spp, self.basis.m)

    def _render_block(self, scene, sensor, seed, spp, r0, r1, w, h):
        b = self.basis
        si, ray, rng, pix, s_idx, valid, lhs = camera_samples(scene, sensor, seed, spp,
                                                               r0, r1, w, h)
        ctx = mi.BSDFContext()
        bsdf = si.bsdf(ray)
        cos_band_lo, cos_band_hi = math.cos(b.theta_max), math.cos(b.theta_min)

        def in_band(d):
            return (d.z >= cos_band_lo) & (d.z <= cos_band_hi)

        if self.bsdf_sampling:
            bs, bs_w = bsdf.sample(ctx, si, rng.next_float32(), mi.Point2f(rng.next_float32(),
                                                                           rng.next_float32()),
                                   valid)
            d_b = si.to_world(bs.wo)
            ok_b = valid & (bs.pdf > 0)
            ok_b &= mi.has_flag(bs.sampled_type, mi.BSDFFlags.Smooth) & in_band(d_b)
            ok_b &= ~scene.ray_test(si.spawn_ray(d_b), ok_b)
            val_b = dr.select(ok_b, bs_w[0], 0.0)
            pdf_b = dr.select(ok_b, bs.pdf, 0.0)
            dr.eval(d_b, val_b, pdf_b)

        cos_a = math.cos(0.5 * b.delta)
        a = 0.5 * b.delta
        channels = []
        K = self.cap_samples
        for j, c in enumerate(b.centres):
            # chord sampling: z = cos θ uniform over the cap's range, then φ uniform over the
            # cap's chord at that z, [φ_j − Δ(z), φ_j + Δ(z)]; density 1/((z_hi − z_lo)·2Δ(z))
            # per solid angle. One sample dimension is aligned with cos θ, along which the
            # integrand varies most, and no sample falls outside the cap.
            tj, pj = float(b.theta[j]), float(b.phi[j])
            z_hi, z_lo = math.cos(max(tj - a, 0.0)), math.cos(min(tj + a, math.pi))
            centre = mi.Vector3f(*[float(v) for v in c])
            lo, span, phi0, ct, st = (mi.Float(v) for v in
                                      (z_lo, z_hi - z_lo, pj, math.cos(tj), math.sin(tj)))
            dr.make_opaque(centre, lo, span, phi0, ct, st)  # one kernel for all caps
            ch = mi.Float(0.0)
            for k in range(K):
                u1, u2 = stratified_pair(rng, pix, s_idx, spp, lhs, f"cap{j}:{k}:{seed}:{r0}")
                cz = lo + u1 * span
                sz = dr.safe_sqrt(1.0 - cz * cz)
                cos_half = (cos_a - cz * ct) / dr.maximum(sz * st, 1e-12)
                half = dr.safe_acos(dr.clip(cos_half, -1.0, 1.0))
                sp, cp = dr.sincos(phi0 + (2.0 * u2 - 1.0) * half)
                d = mi.Vector3f(sz * cp, sz * sp, cz)
                pdf_c = K / dr.maximum(span * 2.0 * half, 1e-20)  # K samples per cap
                wo = si.to_local(d)
                ok = valid & in_band(d) & (half > 0)
                f = bsdf.eval(ctx, si, wo, ok)[0]  # mono: one channel
                if self.bsdf_sampling:
                    f *= _power(pdf_c, bsdf.pdf(ctx, si, wo, ok))
                ok &= f > 0
                ok &= ~scene.ray_test(si.spawn_ray(d), ok)
                val = dr.select(ok, f / pdf_c, 0.0)
                if self.bsdf_sampling and k == 0:
                    inside = dr.dot(d_b, centre) >= cos_a
                    # the cap density at ω_b, for the MIS weight of the BSDF sample
                    zb = d_b.z
                    szb = dr.safe_sqrt(1.0 - zb * zb)
                    hb = dr.safe_acos(dr.clip((cos_a - zb * ct) / dr.maximum(szb * st, 1e-12),
                                              -1.0, 1.0))
                    pdf_cb = K / dr.maximum(span * 2.0 * hb, 1e-20)
                    val += dr.select(inside, val_b * _power(pdf_b, pdf_cb), 0.0)
                ch = ch + dr.block_sum(val, spp) / spp
                dr.eval(ch, rng)
            channels.append(np.array(ch))
        img = np.stack(channels, axis=-1)
        return img.reshape(r1 - r0, w, b.m)


mi.register_integrator("reflectance_field", lambda props: ReflectanceFieldIntegrator(props))


class OnePassRenderer:
    """Renders the basis series of a :class:`simulator.scene.DistantScene` in one pass.

    Parameters: ``spp`` camera samples per pixel (a perfect square stratifies pixel positions
    and cap samples), ``cap_samples`` K directions per cap and camera sample (cost ∝ m·spp·K),
    ``seed``, ``bsdf_sampling`` (MIS with one BSDF sample per camera sample).
    """

    def __init__(self, scene, *, spp: int = 64, seed: int = 0, cap_samples: int = 1,
                 bsdf_sampling: bool = False):
        from .render import check_spp_seed
        check_spp_seed(spp, seed)
        self.scene = scene
        self.spp = spp
        self.seed = seed
        self.integrator = ReflectanceFieldIntegrator().set_basis(
            scene.basis, bsdf_sampling=bsdf_sampling, cap_samples=cap_samples)

    def render_basis(self) -> np.ndarray:
        """The m basis images, (m, H, W) float32 [W/(sr·m²)] per unit cap radiance."""
        t = self.integrator.render(self.scene.scene, seed=self.seed, spp=self.spp)
        dr.sync_thread()
        return np.moveaxis(np.array(t, dtype=np.float32), -1, 0)

    def describe(self) -> dict:
        return {"renderer": "one-pass reflectance field (cap + BSDF sampling, MIS)",
                "spp": self.spp, "seed": self.seed, "cap_samples": self.integrator.cap_samples,
                "bsdf_sampling": self.integrator.bsdf_sampling,
                "variant": mi.variant(), "mitsuba": mi.__version__, "drjit": dr.__version__}
