"""``reflectance_field``: all m basis images of the *distant* rung in one camera pass.

Light transport is linear, so the m images g(L_j) of an illumination series share their
camera rays. For every camera sample (:mod:`.base`: box-filtered, global-index streams,
stratified when the sensor's sampler is) the integrator finds the first surface hit x, then
for every cap j draws K directions ω by chord sampling (:func:`.sampling.chord_sample_cap`:
z = cos θ uniform over the cap's range, φ uniform over its chord at that z,
p_c = 1/((z_hi − z_lo)·2Δ(z)) [1/sr]) and, optionally, one BSDF sample ω_b per camera
sample shared by all caps, both with a shadow ray, combined by the power heuristic. The
estimate of channel j is

    g_j ≈ mean over samples of  f(ω)·cos/p_c · w_c(ω) · V(ω) · 1_band(ω)
                              + f(ω_b)·cos/p_b · w_b(ω_b) · V(ω_b) · 1_cap_j(ω_b) · 1_band(ω_b),

an unbiased estimate of ∫ R(ω, x)·L_j(ω) dσ(ω) (the paper's eq. 2) for direct illumination
by unit radiance [W/(sr·m²)] in cap j. The caps are exact (no environment-map raster).

BSDF sampling is off by default: the camera looks down the axis, so the specular lobes of
flat metals point back into the mirror hole (θ < θ_min, never lit) and metals are lit through
their lobe tails, which cap sampling covers (measured on the PCB: no less noise, 40 % more
time).

*Local rung* (``shadow_rays = false``): for a height-field object that does not shadow
itself beyond the noise, the shadow rays are skipped (V = 1); what that changes is measured
against the distant rung in ``benchmarks/ladder.py``.

One kernel serves every cap (the cap parameters are opaque), launched once per cap and block.

.. pluginparameters::

 * - m, delta_deg, theta_min_deg, theta_max_deg, theta_deg, phi_deg
   - |int|, |float|, string
   - The basis of caps (:mod:`.props`): ``m`` caps of angular diameter ``delta_deg`` on
     rings of equal solid angle over the band, or explicit centres. (Default: m = 60,
     δ = 15°, band [0°, 90°])
 * - cap_samples
   - |int|
   - Directions K per cap and camera sample (cost ∝ m·spp·K). (Default: 1)
 * - bsdf_sampling
   - |bool|
   - One BSDF sample per camera sample, shared by all caps, combined by MIS. (Default: false)
 * - shadow_rays
   - |bool|
   - Trace a shadow ray for every light direction (the distant rung); false is the local
     rung. (Default: true)
 * - cap_group
   - |int|
   - Caps evaluated in one kernel: the texture lookups and shading frame of the first hit,
     common to all caps of the group, are traced and computed once; 0: 10 in the list
     path, and in a wide kernel as many as keep it within :data:`~.base.WIDE_LANES` lanes.
     (Default: 0)
 * - wide
   - |bool| or string
   - Each group of caps one wide kernel of a lane per (camera sample, cap), traced once,
     instead of a list of channels traced one cap at a time (``false``): the same
     estimator and samples, the same images; ``auto``: wide for small blocks
     (:func:`~.base.use_wide`). (Default: auto)
 * - block_samples
   - |int|
   - See :mod:`.base`.
"""
from __future__ import annotations

import math

import numpy as np

from ...runtime import dr, mi
from . import props as P
from .base import WIDE_LANES, CameraPassIntegrator, Wide, register, use_wide, wide_setting
from .sampling import cap_chord_pdf, chord_sample_cap, power_heuristic

PLUGIN = "reflectance_field"
#: Caps per kernel (their shared first-hit work — textures, shading frame — is done once)
CAP_GROUP = 10


class ReflectanceFieldIntegrator(CameraPassIntegrator):
    """The m basis images of the distant (or local) rung in one pass (module docstring)."""

    def __init__(self, props=None):
        props = props if props is not None else mi.Properties()
        super().__init__(props)
        self.basis = P.read_basis(props, plugin=PLUGIN)
        self.cap_samples = P.get(props, "cap_samples", 1, int, plugin=PLUGIN,
                                 what="an integer >= 1", check=lambda v: v >= 1)
        self.bsdf_sampling = bool(props.get("bsdf_sampling", False))
        self.shadow_rays = bool(props.get("shadow_rays", True))
        self.cap_group = P.get(props, "cap_group", 0, int, plugin=PLUGIN,
                               what="an integer >= 0", check=lambda v: v >= 0)
        self.wide = P.get(props, "wide", "auto", wide_setting, plugin=PLUGIN,
                          what="true, false or 'auto'")
        P.reject_unknown(props, plugin=PLUGIN)

    def channel_names(self):
        return [f"basis_{j:03d}" for j in range(self.basis.m)]

    def to_string(self):
        return (f"ReflectanceFieldIntegrator[m={self.basis.m}, cap_samples={self.cap_samples}, "
                f"bsdf_sampling={self.bsdf_sampling}, shadow_rays={self.shadow_rays}]")

    def channels(self, scene, cs):
        if use_wide(self.wide, cs):
            yield from self._wide_channels(scene, cs)
            return
        b, st = self.basis, cs.stream
        si, valid = cs.si, cs.valid
        ctx = mi.BSDFContext()
        bsdf = si.bsdf(cs.ray)
        z_band_lo, z_band_hi = math.cos(b.theta_max), math.cos(b.theta_min)

        def in_band(d):
            return (d.z >= z_band_lo) & (d.z <= z_band_hi)

        def visible(d, active):
            if not self.shadow_rays:
                return active
            return active & ~scene.ray_test(si.spawn_ray(d), active)

        if self.bsdf_sampling:
            bs, bs_w = bsdf.sample(ctx, si, st.next_1d(), st.next_2d(), valid)
            d_b = si.to_world(bs.wo)
            ok_b = valid & (bs.pdf > 0)
            ok_b &= mi.has_flag(bs.sampled_type, mi.BSDFFlags.Smooth) & in_band(d_b)
            ok_b = visible(d_b, ok_b)
            val_b = dr.select(ok_b, bs_w[0], 0.0)
            pdf_b = dr.select(ok_b, bs.pdf, 0.0)
            dr.eval(d_b, val_b, pdf_b)

        a = 0.5 * b.delta
        cos_a = math.cos(a)
        K = self.cap_samples
        size = self.cap_group or CAP_GROUP
        group = []
        for j, c in enumerate(b.centres):
            tj, pj = float(b.theta[j]), float(b.phi[j])
            z_hi, z_lo = math.cos(max(tj - a, 0.0)), math.cos(min(tj + a, math.pi))
            centre = mi.Vector3f(*[float(v) for v in c])
            lo, span, phi0, ct, stj = (mi.Float(v) for v in
                                       (z_lo, z_hi - z_lo, pj, math.cos(tj), math.sin(tj)))
            dr.make_opaque(centre, lo, span, phi0, ct, stj)  # one kernel for all caps
            cap = dict(cos_half_delta=cos_a, cos_tc=ct, sin_tc=stj)
            ch = mi.Float(0.0)
            for k in range(K):
                d, pdf_c, ok = chord_sample_cap(st.next_2d(), z_lo=lo, z_span=span, phi0=phi0,
                                                **cap)
                pdf_c = pdf_c * K  # K samples per cap
                wo = si.to_local(d)
                ok &= valid & in_band(d)
                f = bsdf.eval(ctx, si, wo, ok)[0]  # mono: one channel
                if self.bsdf_sampling:
                    f *= power_heuristic(pdf_c, bsdf.pdf(ctx, si, wo, ok))
                ok &= f > 0
                ok = visible(d, ok)
                val = dr.select(ok, f / pdf_c, 0.0)
                if self.bsdf_sampling and k == 0:
                    inside = dr.dot(d_b, centre) >= cos_a
                    pdf_cb = cap_chord_pdf(d_b, z_span=span, **cap) * K
                    val += dr.select(inside, val_b * power_heuristic(pdf_b, pdf_cb), 0.0)
                ch = ch + val
            group.append(ch)
            if len(group) == size or j == b.m - 1:
                yield group
                group = []

    def _wide_channels(self, scene, cs):
        """The caps ``cap_group`` at a time (0: as many as keep a kernel within
        :data:`~.base.WIDE_LANES` lanes), each group one wide kernel of a lane per (camera
        sample, cap) (:class:`~.base.Wide`), traced once: the first hit, its BSDF and the
        BSDF sample are the camera sample's, gathered, and each lane draws the numbers the
        list path (``wide = false``) draws for its cap, so the images are the same."""
        b, st = self.basis, cs.stream
        ctx = mi.BSDFContext()
        bsdf = cs.si.bsdf(cs.ray)
        z_band_lo, z_band_hi = math.cos(b.theta_max), math.cos(b.theta_min)

        def in_band(d):
            return (d.z >= z_band_lo) & (d.z <= z_band_hi)

        shared = [cs.si, cs.valid, bsdf]
        if self.bsdf_sampling:
            si, valid = cs.si, cs.valid
            bs, bs_w = bsdf.sample(ctx, si, st.next_1d(), st.next_2d(), valid)
            d_b = si.to_world(bs.wo)
            ok_b = valid & (bs.pdf > 0)
            ok_b &= mi.has_flag(bs.sampled_type, mi.BSDFFlags.Smooth) & in_band(d_b)
            if self.shadow_rays:
                ok_b &= ~scene.ray_test(si.spawn_ray(d_b), ok_b)
            shared += [d_b, dr.select(ok_b, bs_w[0], 0.0), dr.select(ok_b, bs.pdf, 0.0)]
        dr.eval(*shared)
        a = 0.5 * b.delta
        cos_a = math.cos(a)
        th = np.asarray(b.theta, np.float64)
        z_hi, z_lo = np.cos(np.maximum(th - a, 0.0)), np.cos(np.minimum(th + a, math.pi))
        caps = [mi.Float(np.asarray(v, np.float32)) for v in (
            z_lo, z_hi - z_lo, np.asarray(b.phi, np.float64), np.cos(th), np.sin(th))]
        centres = mi.Vector3f(*(np.asarray(b.centres, np.float32)[:, k] for k in range(3)))
        K = self.cap_samples
        size = self.cap_group or max(1, min(b.m, WIDE_LANES // max(1, cs.n)))
        for j0 in range(0, b.m, size):
            g = min(size, b.m - j0)
            i, jl = cs.lanes(g)
            j = jl + dr.opaque(mi.UInt32, j0)
            si, valid, bsdf_w, *bsd = (dr.gather(type(v), v, i) for v in shared)
            lst = st.gathered(i, j * K)  # cap j's numbers in the list path
            lo, span, phi0, ct, stj = (dr.gather(mi.Float, v, j) for v in caps)
            centre = dr.gather(mi.Vector3f, centres, j)
            cap = dict(cos_half_delta=cos_a, cos_tc=ct, sin_tc=stj)
            ch = mi.Float(0.0)
            for k in range(K):
                d, pdf_c, ok = chord_sample_cap(lst.next_2d(), z_lo=lo, z_span=span,
                                                phi0=phi0, **cap)
                pdf_c = pdf_c * K  # K samples per cap
                wo = si.to_local(d)
                ok &= valid & in_band(d)
                f = bsdf_w.eval(ctx, si, wo, ok)[0]  # mono: one channel
                if self.bsdf_sampling:
                    f *= power_heuristic(pdf_c, bsdf_w.pdf(ctx, si, wo, ok))
                ok &= f > 0
                if self.shadow_rays:
                    ok &= ~scene.ray_test(si.spawn_ray(d), ok)
                val = dr.select(ok, f / pdf_c, 0.0)
                if self.bsdf_sampling and k == 0:
                    d_b, val_b, pdf_b = bsd
                    inside = dr.dot(d_b, centre) >= cos_a
                    pdf_cb = cap_chord_pdf(d_b, z_span=span, **cap) * K
                    val += dr.select(inside, val_b * power_heuristic(pdf_b, pdf_cb), 0.0)
                ch = ch + val
            yield Wide([ch], g)
        st.dim += b.m * K  # as the list path leaves it


register(PLUGIN, ReflectanceFieldIntegrator)
