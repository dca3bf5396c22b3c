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
their lobe tails, which cap sampling covers: on the PCB BSDF sampling adds time and takes
no noise away (docs/benchmarks.md, "Measurements behind the code's defaults").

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

    def _pass(self, scene, cs) -> dict:
        """What every cap of a block shares: the first hit, its BSDF and, with
        ``bsdf_sampling``, the BSDF sample (its direction, weight and density)."""
        b, st = self.basis, cs.stream
        si, valid = cs.si, cs.valid
        ctx = mi.BSDFContext()
        bsdf = si.bsdf(cs.ray)
        ps = dict(si=si, valid=valid, bsdf=bsdf, ctx=ctx,
                  band=(math.cos(b.theta_max), math.cos(b.theta_min)))
        if self.bsdf_sampling:
            bs, bs_w = bsdf.sample(ctx, si, st.next_1d(), st.next_2d(), valid)
            d_b = si.to_world(bs.wo)
            ok_b = valid & (bs.pdf > 0)
            ok_b &= mi.has_flag(bs.sampled_type, mi.BSDFFlags.Smooth) & _in_band(d_b, ps)
            ok_b = self._visible(scene, si, d_b, ok_b)
            ps["bsdf_sample"] = (d_b, dr.select(ok_b, bs_w[0], 0.0), dr.select(ok_b, bs.pdf, 0.0))
            dr.eval(*ps["bsdf_sample"])
        return ps

    def _visible(self, scene, si, d, active):
        if not self.shadow_rays:
            return active
        return active & ~scene.ray_test(si.spawn_ray(d), active)

    def _cap(self, scene, ps: dict, st, centre, lo, span, phi0, ct, stj):
        """One cap's estimate (:attr:`cap_samples` chord samples of it, drawn from ``st``,
        and the BSDF sample's share by MIS) for the samples of ``ps`` (:meth:`_pass`, or its
        gather onto wide lanes)."""
        si, valid, bsdf, ctx = ps["si"], ps["valid"], ps["bsdf"], ps["ctx"]
        K = self.cap_samples
        cos_a = math.cos(0.5 * self.basis.delta)
        cap = dict(cos_half_delta=cos_a, cos_tc=ct, sin_tc=stj)
        ch = mi.Float(0.0)
        for k in range(K):
            d, pdf_c, ok = chord_sample_cap(st.next_2d(), z_lo=lo, z_span=span, phi0=phi0,
                                            **cap)
            pdf_c = pdf_c * K  # K samples per cap
            wo = si.to_local(d)
            ok &= valid & _in_band(d, ps)
            f = bsdf.eval(ctx, si, wo, ok)[0]  # mono: one channel
            if self.bsdf_sampling:
                f *= power_heuristic(pdf_c, bsdf.pdf(ctx, si, wo, ok))
            ok &= f > 0
            ok = self._visible(scene, si, d, ok)
            val = dr.select(ok, f / pdf_c, 0.0)
            if self.bsdf_sampling and k == 0:
                d_b, val_b, pdf_b = ps["bsdf_sample"]
                inside = dr.dot(d_b, centre) >= cos_a
                pdf_cb = cap_chord_pdf(d_b, z_span=span, **cap) * K
                val += dr.select(inside, val_b * power_heuristic(pdf_b, pdf_cb), 0.0)
            ch = ch + val
        return ch

    def _caps(self):
        """Per cap: (centre, z_lo, z span, φ, cos θ, sin θ) of its chord sampling."""
        b = self.basis
        a = 0.5 * b.delta
        th = [float(t) for t in b.theta]
        z_hi = np.array([math.cos(max(t - a, 0.0)) for t in th])
        z_lo = np.array([math.cos(min(t + a, math.pi)) for t in th])
        return (np.asarray(b.centres, np.float64), z_lo, z_hi - z_lo,
                np.asarray(b.phi, np.float64), np.array([math.cos(t) for t in th]),
                np.array([math.sin(t) for t in th]))

    def channels(self, scene, cs):
        ps = self._pass(scene, cs)
        if use_wide(self.wide, cs):
            yield from self._wide_channels(scene, cs, ps)
            return
        b, size = self.basis, self.cap_group or CAP_GROUP
        centres, *rest = self._caps()
        group = []
        for j in range(b.m):
            centre = mi.Vector3f(*[float(v) for v in centres[j]])
            lo, span, phi0, ct, stj = (mi.Float(float(v[j])) for v in rest)
            dr.make_opaque(centre, lo, span, phi0, ct, stj)  # one kernel for all caps
            group.append(self._cap(scene, ps, cs.stream, centre, lo, span, phi0, ct, stj))
            if len(group) == size or j == b.m - 1:
                yield group
                group = []

    def _wide_channels(self, scene, cs, ps: dict):
        """The caps ``cap_group`` at a time (0: as many as keep a kernel within
        :data:`~.base.WIDE_LANES` lanes), each group one wide kernel of a lane per (camera
        sample, cap) (:class:`~.base.Wide`), traced once: the first hit, its BSDF and the
        BSDF sample are the camera sample's, gathered, and each lane draws the numbers the
        list path (``wide = false``) draws for its cap, so the images are the same."""
        b, st, K = self.basis, cs.stream, self.cap_samples
        shared = ["si", "valid", "bsdf"]
        dr.eval(*(ps[k] for k in shared))
        centres, *rest = self._caps()
        arrays = [mi.Float(np.asarray(v, np.float32)) for v in rest]
        centres = mi.Vector3f(*(np.asarray(centres, np.float32)[:, k] for k in range(3)))
        size = max(1, min(self.cap_group or b.m, WIDE_LANES // max(1, cs.n)))
        for j0 in range(0, b.m, size):
            g = min(size, b.m - j0)
            i, jl = cs.lanes(g)
            j = jl + dr.opaque(mi.UInt32, j0)
            lane = {**ps, **{k: dr.gather(type(ps[k]), ps[k], i) for k in shared}}
            if "bsdf_sample" in ps:
                lane["bsdf_sample"] = tuple(dr.gather(type(v), v, i) for v in ps["bsdf_sample"])
            lst = st.gathered(i, j * K)  # cap j's numbers in the list path
            ch = self._cap(scene, lane, lst, dr.gather(mi.Vector3f, centres, j),
                           *(dr.gather(mi.Float, v, j) for v in arrays))
            yield Wide([ch], g)
        st.dim += b.m * K  # as the list path leaves the stream
        st.rng += mi.Int64(2 * b.m * K)


def _in_band(d, ps):
    """Whether directions ``d`` lie in the basis's band of polar angles."""
    lo, hi = ps["band"]
    return (d.z >= lo) & (d.z <= hi)


register(PLUGIN, ReflectanceFieldIntegrator)
