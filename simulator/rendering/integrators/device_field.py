"""The *device* rung rendered from the camera side: ``device_field`` (all m basis images in
one pass) and ``device_pattern`` (one projector image at a time).

With a pinhole projector at the focal point of an ideal lens, the light leaving the lens is
a collimated beam along +z whose perpendicular irradiance at lens-plane point p is
E⊥·T(p) (T: the projector image). Every mirror point R(p) = (p, f − |p|²/4f) (eq. 3)
scatters that beam with the mirror's BSDF, so the object point x sees the mirror as an area
light: for a camera sample at x (box-filtered pixel, first hit),

    L(x → camera) = ∫ f_obj(x; R→x, camera)·cos_x · L_R · |n_R·d| / |R − x|² dA_R,
    L_R = f_r(R; beam, R→x)·cos(n_R, beam)·E⊥·T(p),   dA_R = dA_p / |n_R·z|,

an integral over the projector plane p. Sampling p with density q(p) [1/mm²] gives

    f_obj·cos_x · M(R) · |n_R·d| / (|R − x|²·|n_R·z|) · E⊥·T(p) / q(p) · V(x, R) · V_beam(R),

M = ``mi.BSDF.eval`` of the mirror (f_r times the cosine toward the beam), V the shadow ray
x → R (it must reach the mirror), V_beam the beam's path from the lens plane up to R. This is
the light transport of the scene the light tracer renders (``ptracer``: projector → ideal
lens → rough mirror → object → camera), estimated from the other end; the tests check one
against the other.

*Multiple scattering* (``mirror_scatters``): the rough concave mirror also scatters light
onto itself, and light the object sends up comes partly back. Per camera sample a random
walk object → x1 → x2 … of BSDF samples is drawn once, and every vertex x_k is connected
to the beam like the object (same p, weighted by the walk's sample weights). Over every
surface (``object_interreflection = true``) that is the path space of the light tracer at
depth 3 + n (ideal lens); by default the walk stays on the mirror.

*The walk through the objects* is sampled for the light the object sends itself, which
its BSDF samples find rarely (:func:`scatter_chain`): from every mirror vertex an *object
branch* aims at a uniform point of the objects' extent (object → mirror → object: the
mirror's lobe, aimed along the axis, sends a few per cent of its samples back to the
object), and at the object point N *split* directions find the walls of pads and parts
seen at grazing angles (object → object; one of their hits resampled ∝ its weight). Each
pair (the walk's own vertex, the branch's or the split's) is *merged* into one vertex, so
that the object's vertices, live on a few per cent of the lanes, take the lanes the other
leaves. Unbiased (tests: the plain walk's mean per ring of caps, the light tracer); on the
default board its per-pixel variance is 0.1–0.3 of the plain walk's
(``benchmarks/transport_events.py``).

- ``device_field``: for every cap j, p uniform over the cap's image in the projector plane —
  a disk, because Φ is the stereographic projection, which maps circles to circles — times
  the calibration c(θ(p)). Returns (H, W, m).
- ``device_pattern``: p drawn from the projector image itself (``projector_image``, a
  texture over [−h, h]² of the lens plane, ``mi.Texture.sample_position``): what the
  projector emits, calibration and projector model included. Returns (H, W, 1).

Valid for the ideal lens (and the collimated rung): the faceted Fresnel lens bends rays off
the axis and needs the light tracer. Direct light on the object only (the object's own
interreflection enters through the walk, with ``object_interreflection``). Units: radiance [W/(sr·m²)] relative, as the
distant rung (calibrated unit radiance arrives at F as 1).

.. pluginparameters::

 * - focal_length_mm, hole_radius_mm, rim_radius_mm
   - |float|
   - The paraboloid (eq. 3) and its hole and rim [mm]. (Default: 50, 13, 2f)
 * - mirror_focal_length_mm
   - |float|
   - The focal length of the mirror as built [mm], where it is not ``focal_length_mm``: the
     connections meet the paraboloid of this f, while the caps' disks, the band and the
     calibration stay those of ``focal_length_mm`` (the projector's images assume it).
     (Default: ``focal_length_mm``)
 * - lens_z_mm
   - |float|
   - Plane of the lens [mm]; the beam starts there. (Default: −20)
 * - mirror
   - |string|
   - Id of the mirror shape in the scene. (Default: ``mirror``)
 * - lens
   - |string|
   - Id of the lens shape in the scene (none is required), left out of the objects' extent
     with the mirror and the emitters. (Default: ``lens``)
 * - calibration_theta_deg, calibration_factor, beam_irradiance
   - string, |float|
   - The calibration c(θ) on a grid of θ and E⊥ (:mod:`catadioptric.simulator.optics.calibration`). (Default:
     derived from the scene's mirror BSDF)
 * - mirror_scatters
   - |int|
   - Scattering events from the beam to the object point seen (1 = beam → mirror → object;
     each further event is one vertex of the walk). (Default: 3)
 * - object_interreflection
   - |bool|
   - Whether the walk of ``mirror_scatters`` also passes through the object (its own
     interreflection: object → object, object → mirror → object): ``false`` keeps the walk
     on the mirror, so that the object's light is direct, as ``max_depth = 2`` says and as
     the distant rung renders it; the light tracer follows every surface. ``false`` is
     biased per cap: with 2 events (the commands' old default) silver's worst cap on the
     default board is 7–13 % low and 55–57 of its 60 caps miss by more than 2 %
     (``benchmarks/transport_ladder.py``), though summed over the caps it is ≤ 1 % of a
     class's mean, which the bright inner caps dominate. The commands render ``true`` with 4
     events and the walk filtered (5 events unfiltered on the brushed part), within max(2 %,
     3 SE) of the event-converged reference per class and cap (``docs/device-rung.md``, the
     default since 2026-12-24); the plugin's default is the least transport, for the
     ladder's lower rungs. (Default: false)
 * - object_branch
   - |bool|
   - With ``object_interreflection``: the object branch from each mirror vertex but the
     last toward the objects' extent (the bounding box of every shape but the mirror, the
     lens and emitters, :meth:`~_DeviceIntegrator.region_of`). (Default: true)
 * - object_splits
   - |int|
   - With the object branch: split directions at the object point for the object's light
     on itself (0: the walk's own sample alone). (Default: 8)
 * - vertex_mis
   - |bool|
   - With ``object_interreflection``: every walk vertex off the mirror is also connected
     to the beam by a sample of its own BSDF, weighted against the cap samples by the
     balance heuristic. Before the object branch it halved silver's walk variance; with
     it, it changes no class's noise measurably and costs 15–25 % more time (measured on
     the default board and the suite's glossy scenes), so it is off. (Default: false)
 * - direct
   - |bool|
   - Whether the object point is connected to the beam itself; ``false`` renders the walk's
     vertices alone (the light scattered again on its way), which the one-pass renderer
     adds at a quarter of the camera samples (``walk_rate``). (Default: true)
 * - mirror_connection
   - string
   - How an object point is connected to the mirror point R(p): ``analytic`` (R and its
     normal from eq. 3, shadow and beam rays tested against every shape but the mirror) or
     ``traced`` (the ray x → R traced through the scene, the mirror mesh included). Equal up
     to the mesh's tessellation; ``analytic`` does not trace against the mirror's tens of
     thousands of triangles, so it is several times faster at equal noise
     (``benchmarks/device_sampler.py``; docs/benchmarks.md).
     (Default: ``analytic``)
 * - m, delta_deg, theta_min_deg, theta_max_deg, theta_deg, phi_deg
   - |int|, |float|, string
   - ``device_field`` only: the basis (:mod:`.props`).
 * - cap_samples
   - |int|
   - ``device_field`` only: projector-plane points per cap and camera sample. (Default: 1)
 * - cap_group
   - |int|
   - ``device_field`` only: caps evaluated in one kernel (shared first-hit and walk work is
     done once); 0: 10 in the list path, and in a wide kernel as many as keep it within
     :data:`~.base.WIDE_LANES` lanes (all 60 caps of a 128² block at spp ≤ 16). (Default: 0)
 * - wide
   - |bool| or string
   - ``device_field`` only: each group of caps is one wide kernel of a lane per (camera
     sample, ``lane_caps`` caps), traced once, instead of a list of channels traced one cap
     at a time (``false``): the same estimator, samples and images; ``auto``: wide for
     blocks of at most :data:`~.base.WIDE_MAX_SAMPLES` camera samples, where tracing
     costs more than the wide kernels' gathers (:func:`~.base.use_wide`). (Default: auto)
 * - lane_caps
   - |int|
   - ``device_field`` only: caps per lane of a wide kernel; they share the lane's camera
     sample work. (Default: 5)
 * - projector_image
   - |texture|
   - ``device_pattern`` only: the projector image T (its values times E⊥ are the beam's
     irradiance), sampled by ``sample_position``.
 * - projector_half_width_mm
   - |float|
   - ``device_pattern`` only: the image covers [−h, h]² of the lens plane. (Default: the rim)
 * - samples
   - |int|
   - ``device_pattern`` only: projector-plane points per pixel sample: the pass runs
     ``spp × samples`` camera samples of one projector-plane point each (a pixel sample's
     points, its walk and its position in the pixel drawn afresh), one kernel per block.
     Far more efficient (1/(noise²·time)) than a loop of ``samples`` points per camera
     sample, whose every iteration is traced and launched on its own (docs/benchmarks.md).
     (Default: 1)
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from ...optics.device import DeviceOptics
from ...errors import InputError
from ...optics.geometry import DeviceGeometry, cap_disk
from ...runtime import dr, mi
from . import props as P
from .base import WIDE_LANES, CameraPassIntegrator, Wide, register, use_wide, wide_setting
from .sampling import disk_sample


#: Caps per lane of a wide kernel (``lane_caps``): a lane's caps share its camera sample's
#: work (the first hit, the walk, the gathers); each adds its own code to the trace.
LANE_CAPS = 5

#: The plugins' defaults are the simulator's own: the default paraboloid and optics.
_GEOMETRY, _OPTICS = DeviceGeometry(), DeviceOptics()


def connect(scene, si, bsdf, ctx, valid, px, py, *, f: float, z_lens: float, mirror_ptr,
            occluders=None, mirror_bsdf=None, with_pdf: bool = False):
    """The estimator's geometry for projector-plane points (px, py) [mm], without E⊥·T/q.

    ``occluders`` None (``mirror_connection = "traced"``): the ray x → R is traced through
    the scene and must first hit the mirror, whose hit gives R and its shading frame.
    Otherwise (``"analytic"``): R = (p, f − |p|²/4f) (eq. 3) and its normal
    −(px/2f, py/2f, 1)/‖·‖ are the paraboloid's own, and the shadow ray x → R and the beam's
    ray R → lens are tested against ``occluders``, a scene of every shape but the mirror
    (the mirror cannot block them: the segment between an object point below the concave
    mirror, or a point on it, and a point of it lies on its reflecting side). Equal to the
    traced connection up to the mesh's tessellation (its chords, its interpolated normals),
    without tracing against the mirror's mesh.

    ``with_pdf``: also the density [1/mm²] in the projector plane with which a sample of
    the BSDF at ``si`` reaches R(p) (its solid-angle pdf times dω/dA_p = |n_R·d| /
    (|R − x|²·|n_R·z|)), for the weights of :func:`transport`'s MIS."""
    rz = f - (px * px + py * py) / (4.0 * f)
    if occluders is None:
        d = dr.normalize(mi.Point3f(px, py, rz) - si.p)
        f_obj, pdf = _eval(bsdf, ctx, si, d, valid, with_pdf)
        ok = valid & (f_obj > 0)
        si_m = scene.ray_intersect(si.spawn_ray(d), ok)
        ok &= si_m.is_valid() & (si_m.shape == mirror_ptr)
        n_m, dist2, m_bsdf = si_m.sh_frame.n, dr.square(si_m.t), si_m.bsdf()
        test = scene
    else:
        r, n_m, si_m = _paraboloid(px, py, f)
        delta = r - si.p
        dist2 = dr.squared_norm(delta)
        d = delta * dr.rsqrt(dist2)
        f_obj, pdf = _eval(bsdf, ctx, si, d, valid, with_pdf)
        ok = valid & (f_obj > 0) & (dr.dot(n_m, d) < 0)  # R seen from its reflecting side
        ok &= ~occluders.ray_test(si.spawn_ray_to(r), ok)
        si_m.wi = si_m.to_local(-d)
        m_bsdf, test = mirror_bsdf, occluders
    ok, m_val, geo = _beam_at(ctx, si_m, n_m, m_bsdf, test, ok, d, dist2, z_lens)
    val = dr.select(ok, f_obj * m_val * geo, 0.0)
    return (val, pdf * geo) if with_pdf else val


def _paraboloid(px, py, f: float):
    """The mirror point R(p) = (p, f − |p|²/4f) over projector-plane points (px, py) [mm]
    (eq. 3), its normal −(px/2f, py/2f, 1)/‖·‖ (toward F) and an interaction there (its
    ``wi`` left to the caller)."""
    r = mi.Point3f(px, py, f - (px * px + py * py) / (4.0 * f))
    n_m = dr.normalize(mi.Vector3f(-px / (2.0 * f), -py / (2.0 * f), -1.0))
    si_m = dr.zeros(mi.SurfaceInteraction3f, dr.width(px))
    si_m.p, si_m.n, si_m.sh_frame = r, n_m, mi.Frame3f(n_m)
    return r, n_m, si_m


def _beam_at(ctx, si_m, n_m, m_bsdf, test, ok, d, dist2, z_lens: float):
    """The beam's side of a connection to the mirror interaction ``si_m`` (normal ``n_m``,
    reached along d at squared distance dist2): ``ok`` with the beam's path up from the lens
    plane unblocked in ``test``, the mirror's BSDF toward the beam (M, times its cosine) and
    the measure's factor |n_R·d| / (dist²·|n_R·z|) from the projector plane to the solid
    angle at the far end."""
    down = mi.Vector3f(0.0, 0.0, -1.0)
    beam = si_m.spawn_ray(down)
    beam.maxt = dr.maximum(si_m.p.z - z_lens, 0.0) * 0.999
    ok &= ~test.ray_test(beam, ok)
    m_val = m_bsdf.eval(ctx, si_m, si_m.to_local(down), ok)[0]
    geo = dr.abs(dr.dot(n_m, d)) / (dist2 * dr.maximum(dr.abs(n_m.z), 1e-6))
    return ok, m_val, geo


def _bsdf_ray(scene, si, bsdf, ctx, stream, active):
    """A direction drawn from the BSDF at ``si`` (three numbers of ``stream``) and its first
    hit: (the sample, its weight f·cos/pdf, the world direction, the hit, whether it is a
    smooth sample that hit a surface)."""
    bs, bw = bsdf.sample(ctx, si, stream.next_1d(), stream.next_2d(), active)
    ok = active & (bs.pdf > 0) & mi.has_flag(bs.sampled_type, mi.BSDFFlags.Smooth)
    d = si.to_world(bs.wo)
    hit = scene.ray_intersect(si.spawn_ray(d), ok)
    return bs, bw[0], d, hit, ok & hit.is_valid()


def _eval(bsdf, ctx, si, d, valid, with_pdf: bool):
    """The BSDF (times the cosine) toward world direction d, and its pdf when asked."""
    if not with_pdf:
        return bsdf.eval(ctx, si, si.to_local(d), valid)[0], None
    val, pdf = bsdf.eval_pdf(ctx, si, si.to_local(d), valid)
    return val[0], pdf


@dataclasses.dataclass
class Vertex:
    """One vertex x_k of the walk (:func:`scatter_chain`): its interaction (``wi`` points
    back along the chain), its BSDF, the product ``w`` of the sample weights f·cos/pdf up to
    it and its mask ``ok``. Where it lies off the mirror (``off``) and the walk samples
    vertices' BSDFs (``vertex_mis``), also its own BSDF sample toward the beam: the
    projector-plane point (``bx``, ``by``) [mm] of the mirror point R' it reaches, the
    estimate ``bval`` = w·(f·cos/pdf)·M(R')·V without E⊥·T, and the density ``bpdf``
    [1/mm²] of that technique at R' (:func:`transport`)."""

    si: object
    bsdf: object
    w: object
    ok: object
    wc: object = None
    off: object = None
    bx: object = None
    by: object = None
    bval: object = None
    bpdf: object = None

    @property
    def weight(self):
        """The weight of the vertex's own connections: ``wc`` where it is set (a merged or
        partitioned vertex), else the walk's ``w``."""
        return self.w if self.wc is None else self.wc

    def gather(self, i) -> "Vertex":
        """The vertex of camera samples ``i`` (a wide kernel's lanes)."""
        g = {"si": dr.gather(mi.SurfaceInteraction3f, self.si, i),
             "bsdf": dr.gather(mi.BSDFPtr, self.bsdf, i),
             "w": dr.gather(mi.Float, self.w, i), "ok": dr.gather(mi.Bool, self.ok, i)}
        if self.wc is not None:
            g["wc"] = dr.gather(mi.Float, self.wc, i)
        if self.off is not None:
            g["off"] = dr.gather(mi.Bool, self.off, i)
            g.update({k: dr.gather(mi.Float, getattr(self, k), i)
                      for k in ("bx", "by", "bval", "bpdf")})
        return Vertex(**g)


def transport(scene, si, bsdf, ctx, ok, chain, px, py, direct: bool = True, q_light=None,
              **kw):
    """Light from projector-plane points (px, py) reaching ``si``: directly (beam → R(p) →
    object; unless ``direct`` is false) and through each vertex of the walk ``chain`` (beam
    → R(p) → x_k → … → object), without E⊥·T/q. ``kw``: ``f``, ``z_lens``, ``mirror_ptr``
    of :func:`connect`.

    A vertex with its own BSDF sample (:class:`Vertex`, ``off``) is connected by two
    techniques, the light's point p (density ``q_light`` [1/mm²], which the caller divides
    by) and the vertex's BSDF sample (:func:`sampled_light`), weighted by the balance
    heuristic (Veach 1997, ch. 9): here the light's part, weight q_light/(q_light + q_b)."""
    val = connect(scene, si, bsdf, ctx, ok, px, py, **kw) if direct else mi.Float(0.0)
    for v in chain:
        w = v.weight
        active = ok & v.ok
        if v.off is None or q_light is None:
            val += w * connect(scene, v.si, v.bsdf, ctx, active, px, py, **kw)
            continue
        c, q_b = connect(scene, v.si, v.bsdf, ctx, active, px, py, with_pdf=True, **kw)
        weight = dr.select(v.off, q_light / (q_light + q_b), 1.0)
        val += w * dr.select(weight > 0, c * weight, 0.0)
    return val


def sampled_light(chain, light_at):
    """The BSDF-sampled part of :func:`transport`'s MIS: Σ_k bval_k·E(p'_k)·q_b/(q_light(p'_k)
    + q_b), ``light_at(px, py)`` → (E⊥·T(p) with the calibration [relative], q_light(p)
    [1/mm²]) of the light technique at the vertices' points p'_k."""
    val = mi.Float(0.0)
    for v in chain:
        if v.off is None:
            continue
        emitted, q_light = light_at(v.bx, v.by)
        weight = v.bpdf / (q_light + v.bpdf)
        val += dr.select(v.off & (v.bval > 0), v.bval * emitted * weight, 0.0)
    return val


def sample_to_beam(scene, v: Vertex, ctx, stream, *, f: float, z_lens: float, mirror_ptr,
                   occluders=None, mirror_bsdf=None) -> Vertex:
    """``v`` with its own BSDF sample toward the beam (:class:`Vertex`): a direction drawn
    from its BSDF, traced to the mirror (its first hit must be the mirror), the mirror point
    R' taken on the paraboloid (eq. 3) at the hit's projector-plane point as
    :func:`connect` takes it, and the beam's path R' → lens tested."""
    si = v.si
    bs, bw, d, hit, ok = _bsdf_ray(scene, si, v.bsdf, ctx, stream, v.ok)
    ok &= hit.shape == mirror_ptr
    px, py = hit.p.x, hit.p.y
    if occluders is None:
        r, n_m, m_bsdf, test = hit.p, hit.sh_frame.n, hit.bsdf(), scene
        si_m = hit
    else:
        r, n_m, si_m = _paraboloid(px, py, f)
        m_bsdf, test = mirror_bsdf, occluders
    delta = r - si.p
    dist2 = dr.squared_norm(delta)
    dn = delta * dr.rsqrt(dist2)
    si_m.wi = si_m.to_local(-dn)
    ok &= dr.dot(n_m, dn) < 0
    ok, m_val, geo = _beam_at(ctx, si_m, n_m, m_bsdf, test, ok, dn, dist2, z_lens)
    off = v.ok & (si.shape != mirror_ptr)
    bval = dr.select(ok & off, v.weight * bw * m_val, 0.0)
    out = Vertex(v.si, v.bsdf, v.w, v.ok, v.wc, off, px, py, bval, bs.pdf * geo)
    dr.eval(out.off, out.bx, out.by, out.bval, out.bpdf)
    return out


def toward_pdf(p, d, region):
    """Solid-angle density [1/sr] with which :func:`scatter_chain`'s object branch draws
    direction d from point p: a uniform point of the rectangle ``region`` = (x0, x1, y0, y1,
    z) [mm] (the objects' extent at their top), 0 where the ray misses it."""
    x0, x1, y0, y1, z = region
    t = (z - p.z) / d.z
    q = p + d * t
    inside = (t > 0) & (q.x >= x0) & (q.x <= x1) & (q.y >= y0) & (q.y <= y1)
    return dr.select(inside, t * t / ((x1 - x0) * (y1 - y0) * dr.abs(d.z)), 0.0)


def _split(scene, si, bsdf, ctx, valid, stream, n: int, mirror) -> Vertex:
    """:func:`scatter_chain`'s ``splits``: n BSDF directions from ``si``, one of those whose
    first hit is off the mirror chosen ∝ its weight f·cos/pdf (a reservoir), returned as a
    vertex of weight Σ weights / n (not walked on)."""
    total = mi.Float(0.0)
    chosen = dr.zeros(mi.Vector3f, dr.width(valid))
    for _ in range(n):
        _, bw, d, hit, ok = _bsdf_ray(scene, si, bsdf, ctx, stream, valid)
        ok &= (hit.shape != mirror) & (bw > 0)
        wt = dr.select(ok, bw, 0.0)
        total += wt
        u = stream.next_1d()
        take = ok & (u * total < wt)  # keeps each candidate with probability wt / Σ
        chosen = dr.select(take, d, chosen)
        dr.eval(total, chosen)
    ok = valid & (total > 0)
    hit = scene.ray_intersect(si.spawn_ray(chosen), ok)
    ok &= hit.is_valid()
    w = dr.select(ok, total / n, 0.0)
    return Vertex(hit, hit.bsdf(), w, ok, w)


#: Where both of a merged pair are live (:func:`_merge`): the probability of keeping the
#: object's vertex (the split's hit, the branch's), whose light varies far more from sample
#: to sample than the walk's own vertex's beside it (on the mirror, smooth).
MERGE_KEEP = 0.75


def _merge(a: Vertex, b: Vertex, u) -> Vertex:
    """One vertex in place of two (:func:`scatter_chain`): where both are live, b (the
    object's vertex) with probability :data:`MERGE_KEEP` and a otherwise, each weighted by
    the inverse of its probability; where one is live, that one. Each vertex's connections
    cost a lane whether it is live or not, and the object's own vertices (a split's hit, the
    walk's last direction beside the branch) are live on a few per cent of the lanes:
    merged, they take the lanes the other leaves, at no further cost."""
    wa = a.weight
    live_a, live_b = a.ok & (wa > 0), b.ok & (b.wc > 0)
    both = live_a & live_b
    pick_a = live_a & (~live_b | (u >= MERGE_KEEP))
    scale = dr.select(both, dr.select(pick_a, 1.0 / (1.0 - MERGE_KEEP), 1.0 / MERGE_KEEP), 1.0)
    si = dr.select(pick_a, a.si, b.si)
    out = Vertex(si, dr.select(pick_a, a.bsdf, b.bsdf), dr.select(pick_a, a.w, b.w),
                 live_a | live_b, dr.select(pick_a, wa, b.wc) * scale)
    dr.eval(out.si, out.bsdf, out.ok, out.wc)
    return out


def scatter_chain(scene, si, bsdf, ctx, valid, stream, n: int, mirror_ptr=None,
                  vertex_mis: dict | None = None, toward=None, splits: int = 0
                  ) -> list[Vertex]:
    """The walk for multiple scattering: n − 1 BSDF samples from the object onward, over any
    surface, or — ``mirror_ptr`` given — over the mirror only (a vertex elsewhere ends the
    walk: the object's own interreflection left out). Returns the vertices x_k, k = 1 … n − 1
    (:class:`Vertex`). The samples drawn do not depend on ``mirror_ptr`` (the same seed, the
    same walk).

    ``toward`` = (the mirror's shape pointer, ``region``, the lens plane z [mm]) (the
    walk through the objects;
    ``region`` = (x0, x1, y0, y1, z) [mm], :func:`toward_pdf`):
    from each vertex on the mirror but the last, a second direction toward a uniform point
    of the objects' extent is drawn and its first hit connected as a vertex of its own (not
    walked on): the light the object sends to the mirror and the mirror back (object →
    mirror → object), which the mirror's lobe, aimed along the axis, finds by its own
    samples only rarely. The directions are partitioned: those toward the extent are the
    branch's, and the walk's own next vertex is connected (its ``wc``) only where its
    direction is not; the walk goes on with its own weight ``w``.

    ``splits`` N (with ``toward``): the light the object sends itself directly (object →
    object: the walls of pads and parts, which a BSDF sample from the object point finds
    only at grazing angles, rarely) is estimated from N further directions drawn at the
    object point: of those whose first hit is off the mirror, one is chosen with
    probability ∝ its sample weight f·cos/pdf (resampling; weight Σ/N: unbiased) and
    connected as a vertex of its own; the walk's own first vertex is then connected only
    where it lies on the mirror.

    ``vertex_mis`` (the connection's keywords, :func:`connect`): each vertex off the mirror
    also gets its own BSDF sample toward the beam (:func:`sample_to_beam`), drawn after the
    walk's."""
    chain = []
    cur_si, cur_bsdf, w, ok = si, bsdf, mi.Float(1.0), valid
    branch = toward is not None and mirror_ptr is None
    mirror, region, z_lens = toward if branch else (None, None, None)
    for step in range(n - 1):
        ok_prev, w_prev = ok, w
        _, bw, d, nxt, ok = _bsdf_ray(scene, cur_si, cur_bsdf, ctx, stream, ok)
        if mirror_ptr is not None:
            ok &= nxt.shape == mirror_ptr
        w = dr.select(ok, w * bw, 0.0)
        wc = None
        split = None
        if branch and splits and step == 0:
            wc = dr.select(nxt.shape == mirror, w, 0.0)
            split = _split(scene, cur_si, cur_bsdf, ctx, ok_prev, stream, splits, mirror)
        if branch and step >= 1:
            on_mirror = ok_prev & (cur_si.shape == mirror)
            # the directions toward the objects' extent are the branch's, the rest the walk's
            p_t = dr.select(on_mirror, toward_pdf(cur_si.p, d, region), 0.0)
            # nor where it lands on the lens plane, which the beam leaves and cannot light
            wc = dr.select((p_t > 0) | (nxt.p.z <= z_lens + 1e-3), 0.0, w)
            u = stream.next_2d()
            x0, x1, y0, y1, z = region
            target = mi.Point3f(x0 + (x1 - x0) * u.x, y0 + (y1 - y0) * u.y, z)
            db = dr.normalize(target - cur_si.p)
            p_b = toward_pdf(cur_si.p, db, region)
            f_b = cur_bsdf.eval(ctx, cur_si, cur_si.to_local(db), on_mirror)[0]
            ok_b = on_mirror & (p_b > 0) & (f_b > 0)
            hit = scene.ray_intersect(cur_si.spawn_ray(db), ok_b)
            ok_b &= hit.is_valid()
            w_b = dr.select(ok_b, w_prev * f_b / p_b, 0.0)
            dr.eval(hit, ok_b, w_b)
        dr.eval(nxt, ok, w)
        cur_si, cur_bsdf = nxt, nxt.bsdf()
        own = Vertex(cur_si, cur_bsdf, w, ok, wc)
        other = split if split is not None else (
            Vertex(hit, hit.bsdf(), w_b, ok_b, w_b) if wc is not None else None)
        chain.append(own if other is None else _merge(own, other, stream.next_1d()))
    if vertex_mis is not None and mirror_ptr is None:
        chain = [sample_to_beam(scene, v, ctx, stream, **vertex_mis) for v in chain]
    return chain


class _DeviceIntegrator(CameraPassIntegrator):
    """What both device integrators read and check."""

    plugin = ""

    def __init__(self, props=None):
        props = props if props is not None else mi.Properties()
        super().__init__(props)
        pl = self.plugin
        pos = dict(plugin=pl, what="a positive number [mm]",
                   check=lambda v: v > 0 and math.isfinite(v))
        self.f = P.get(props, "focal_length_mm", _GEOMETRY.focal_length_mm, float, **pos)
        self.hole = P.get(props, "hole_radius_mm", _GEOMETRY.hole_radius_mm, float, plugin=pl,
                          what="a number >= 0 [mm]", check=lambda v: v >= 0)
        self.rim = P.get(props, "rim_radius_mm", 2 * self.f, float, **pos)
        self.f_mirror = P.get(props, "mirror_focal_length_mm", self.f, float, **pos)
        if not self.hole < self.rim:
            raise InputError(f"{pl}: hole_radius_mm must be < rim_radius_mm")
        self.z_lens = P.get(props, "lens_z_mm", _OPTICS.lens_z_mm, float, plugin=pl,
                            what="a number < 0 [mm]", check=lambda v: v < 0)
        self.mirror_id = str(props.get("mirror", "mirror"))
        self.lens_id = str(props.get("lens", "lens"))
        if self.lens_id == self.mirror_id:
            raise InputError(f"{pl}: lens and mirror name the same shape id "
                             f"{self.mirror_id!r}")
        self.mirror_scatters = P.get(props, "mirror_scatters", _OPTICS.mirror_bounces, int,
                                     plugin=pl,
                                     what="an integer in [1, 8]", check=lambda v: 1 <= v <= 8)
        th = P.array(props, "calibration_theta_deg", plugin=pl)
        fac = P.array(props, "calibration_factor", plugin=pl)
        if (th is None) != (fac is None) or (th is not None and th.size != fac.size):
            raise InputError(f"{pl}: calibration_theta_deg and calibration_factor go together, "
                             "with the same length")
        self.calibration = None if th is None else (np.radians(th), fac, P.get(
            props, "beam_irradiance", 1.0, float, **dict(pos, what="a positive number")))
        self.object_interreflection = P.get(
            props, "object_interreflection", False, P.strict_bool, plugin=pl,
            what="true or false")
        self.direct = P.get(props, "direct", True, P.strict_bool, plugin=pl,
                            what="true or false")
        if not self.direct and self.mirror_scatters < 2:
            raise InputError(f"{pl}: direct = false needs mirror_scatters >= 2 (the walk is "
                             "all there is to render)")
        self.vertex_mis = P.get(props, "vertex_mis", False, P.strict_bool, plugin=pl,
                                what="true or false")
        self.object_branch = P.get(props, "object_branch", True, P.strict_bool, plugin=pl,
                                   what="true or false")
        self.object_splits = P.get(props, "object_splits", 8, int, plugin=pl,
                                   what="an integer in [0, 64]",
                                   check=lambda v: 0 <= v <= 64)
        self.mirror_connection = P.get(
            props, "mirror_connection", "analytic", str, plugin=pl,
            what="'analytic' or 'traced'", check=lambda v: v in ("analytic", "traced"))
        self._scene_cache = {}

    def mirror_of(self, scene):
        """The mirror shape (by id) of ``scene``."""
        def find():
            shapes = [s for s in scene.shapes() if s.id() == self.mirror_id]
            if len(shapes) != 1:
                raise InputError(f"{self.plugin}: the scene has {len(shapes)} shapes with id "
                                 f"{self.mirror_id!r}; expected one (the mirror)")
            return shapes[0]
        return self._per_scene("mirror", scene, find)

    def _per_scene(self, what: str, scene, make):
        """``make()`` computed once per scene. The scene is kept with its value, so that its
        ``id`` cannot be reused by another scene while the entry lives."""
        entry = self._scene_cache.get((what, id(scene)))
        if entry is None or entry[0] is not scene:
            entry = self._scene_cache[what, id(scene)] = (scene, make())
        return entry[1]

    def calibration_of(self, scene):
        """(θ grid [rad], c(θ), E⊥): given, or derived from the mirror's BSDF."""
        if self.calibration is None:
            from ...optics.calibration import Calibration
            g = DeviceGeometry(focal_length_mm=self.f, hole_radius_mm=self.hole,
                               rim_radius_mm=self.rim)
            cal = Calibration.derive(g, bsdf=self.mirror_of(scene).bsdf())
            self.calibration = (cal.theta, cal.factor, cal.beam_irradiance)
        return self.calibration

    def check_scene(self, scene):
        self.mirror_of(scene)

    def occluders_of(self, scene):
        """A scene of every shape of ``scene`` but the mirror: what the analytic connection
        traces its shadow and beam rays against (built once per scene)."""
        return self._per_scene("occluders", scene, lambda: mi.load_dict(
            # each shape under its own id: loading a dict names its objects by their keys
            # (another key would rename the scene's own shapes)
            {"type": "scene", **{s.id() or f"_shape{i}": s for i, s in enumerate(scene.shapes())
                                 if s.id() != self.mirror_id}}))

    def region_of(self, scene):
        """The objects' extent (x0, x1, y0, y1, z_top) [mm]: the bounding box of every shape
        but the mirror, the lens and emitters, toward which the walk's object branch aims
        (:func:`scatter_chain`); None without such shapes."""
        def find():
            boxes = [s.bbox() for s in scene.shapes()
                     if s.id() not in (self.mirror_id, self.lens_id) and not s.is_emitter()]
            if not boxes:
                return None
            lo = np.min([[b.min.x, b.min.y] for b in boxes], axis=0)
            hi = np.max([[b.max.x, b.max.y, b.max.z] for b in boxes], axis=0)
            return (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]), float(hi[2]))
        return self._per_scene("region", scene, find)

    def _toward(self, scene, kw):
        """``toward`` of :func:`scatter_chain`, or None."""
        region = self.region_of(scene) if self.object_branch else None
        return None if region is None else (kw["mirror_ptr"], region, self.z_lens)

    def _connection(self, scene):
        mirror = self.mirror_of(scene)
        kw = dict(f=self.f_mirror, z_lens=self.z_lens, mirror_ptr=mi.ShapePtr(mirror))
        if self.mirror_connection == "analytic":
            kw.update(occluders=self.occluders_of(scene), mirror_bsdf=mirror.bsdf())
        return kw


class DeviceFieldIntegrator(_DeviceIntegrator):
    """The m basis images of the device rung in one camera pass (module docstring)."""

    plugin = "device_field"

    def __init__(self, props=None):
        props = props if props is not None else mi.Properties()
        super().__init__(props)
        self.basis = P.read_basis(props, plugin=self.plugin)
        self.cap_samples = P.get(props, "cap_samples", 1, int, plugin=self.plugin,
                                 what="an integer >= 1", check=lambda v: v >= 1)
        self.cap_group = P.get(props, "cap_group", 0, int, plugin=self.plugin,
                               what="an integer >= 0", check=lambda v: v >= 0)
        self.wide = P.get(props, "wide", "auto", wide_setting, plugin=self.plugin,
                          what="true, false or 'auto'")
        self.lane_caps = P.get(props, "lane_caps", LANE_CAPS, int, plugin=self.plugin,
                               what="an integer >= 1", check=lambda v: v >= 1)
        P.reject_unknown(props, plugin=self.plugin)

    def channel_names(self):
        return [f"basis_{j:03d}" for j in range(self.basis.m)]

    def to_string(self):
        return (f"DeviceFieldIntegrator[m={self.basis.m}, f={self.f} mm, "
                f"mirror_scatters={self.mirror_scatters}, cap_samples={self.cap_samples}, "
                f"direct={self.direct}, object_interreflection={self.object_interreflection}"
                f", wide={self.wide}]")

    def _caps(self):
        """Per cap: its disk's centre, radius [mm] and area [mm²] in the projector plane."""
        b = self.basis
        d = np.array([cap_disk(float(b.theta[j]), float(b.phi[j]), b.delta, self.f)
                      for j in range(b.m)], np.float64)
        return d[:, 0], d[:, 1], d[:, 2], math.pi * d[:, 2] * d[:, 2]

    def _pass(self, scene, cs) -> dict:
        """What every cap of a block shares: the first hit, its BSDF, the walk (drawn once per
        camera sample), the calibration and the connection's parameters."""
        b, f = self.basis, self.f
        si = cs.si
        theta_c, factor, e = self.calibration_of(scene)
        kw = self._connection(scene)
        ctx = mi.BSDFContext()
        bsdf = si.bsdf(cs.ray)
        # the walk object → x1 → … is drawn once per camera sample and shared by all caps
        chain = scatter_chain(scene, si, bsdf, ctx, cs.valid, cs.stream, self.mirror_scatters,
                              None if self.object_interreflection else kw["mirror_ptr"],
                              kw if self.vertex_mis else None, self._toward(scene, kw),
                              self.object_splits)
        return dict(si=si, valid=cs.valid, bsdf=bsdf, chain=chain, ctx=ctx, kw=kw, e=e,
                    cal=(mi.Float(np.asarray(factor, np.float32)), float(theta_c[0]),
                         float(theta_c[1] - theta_c[0]), len(theta_c)),
                    band=(self.hole, min(self.rim, 2 * f * math.tan(b.theta_max / 2))))

    def _cap(self, scene, ps: dict, st, cx, cy, radius, area):
        """One cap's estimate (:attr:`cap_samples` points of its disk, drawn from ``st``) for
        the samples of ``ps`` (:meth:`_pass`, or its gather onto wide lanes)."""
        K, e = self.cap_samples, ps["e"]
        q_light = K / area  # the K points' density in the disk [1/mm²] (balance heuristic)
        ch = mi.Float(0.0)
        for _ in range(K):
            px, py = disk_sample(st.next_2d(), cx, cy, radius)
            ok, c = self._calibrated(ps, px, py)
            ok &= ps["valid"]
            val = transport(scene, ps["si"], ps["bsdf"], ps["ctx"], ok, ps["chain"], px, py,
                            self.direct, q_light, **ps["kw"])
            ch = ch + val * (c * e * area / K)

        def light_at(px, py):  # the cap's light at the vertices' own samples, and its density
            inside, c = self._calibrated(ps, px, py)
            inside &= dr.square(px - cx) + dr.square(py - cy) <= dr.square(radius)
            return dr.select(inside, c * e, 0.0), dr.select(inside, q_light, 0.0)
        return ch + sampled_light(ps["chain"], light_at)

    def _calibrated(self, ps: dict, px, py):
        """Whether projector-plane points (px, py) [mm] lie in the basis's band (the hole
        to θ_max or the rim), and the calibration c(θ(p)) there, linear in θ."""
        cal_c, t0, dt, nc = ps["cal"]
        r_lo, r_hi = ps["band"]
        rho = dr.sqrt(px * px + py * py)
        theta = 2.0 * dr.atan(rho / (2.0 * self.f))
        x = dr.clip((theta - t0) / dt, 0.0, nc - 1.000001)
        i0 = mi.UInt32(dr.floor(x))
        fr = x - mi.Float(i0)
        c = (dr.gather(mi.Float, cal_c, i0) * (1 - fr)
             + dr.gather(mi.Float, cal_c, dr.minimum(i0 + 1, nc - 1)) * fr)
        return (rho >= r_lo) & (rho <= r_hi), c

    def channels(self, scene, cs):
        ps = self._pass(scene, cs)
        if use_wide(self.wide, cs):
            yield from self._wide_channels(scene, cs, ps)
            return
        b, size = self.basis, self.cap_group or 10
        caps = self._caps()
        group = []
        for j in range(b.m):
            cx, cy, radius, area = (mi.Float(float(v[j])) for v in caps)
            dr.make_opaque(cx, cy, radius, area)  # one kernel for all caps
            group.append(self._cap(scene, ps, cs.stream, cx, cy, radius, area))
            if len(group) == size or j == b.m - 1:
                yield group
                group = []

    def _wide_channels(self, scene, cs, ps: dict):
        """The caps ``cap_group`` at a time, each group one wide kernel of a lane per
        (camera sample, ``lane_caps`` caps) (:class:`~.base.Wide`): the connection is traced
        once per group instead of once per cap. The first hit, its BSDF and the walk are the
        camera sample's, gathered, and each lane draws the numbers the list path
        (``wide = false``) draws for its caps (:meth:`~.sampling.SampleStream.gathered`):
        the same estimator, the same samples, the same images."""
        b, st, K = self.basis, cs.stream, self.cap_samples
        dr.eval(ps["bsdf"])
        caps = [mi.Float(np.asarray(v, np.float32)) for v in self._caps()]
        size = max(1, min(self.cap_group or b.m, WIDE_LANES // max(1, cs.n)))
        r = self.lane_caps
        for j0 in range(0, b.m, size):
            g = min(size, b.m - j0)
            i, u = cs.lanes(-(-g // r))
            j = u * r + dr.opaque(mi.UInt32, j0)  # the lane's first cap
            lane = {**ps, "si": dr.gather(mi.SurfaceInteraction3f, ps["si"], i),
                    "bsdf": dr.gather(mi.BSDFPtr, ps["bsdf"], i),
                    "valid": dr.gather(mi.Bool, ps["valid"], i),
                    "chain": [v.gather(i) for v in ps["chain"]]}
            lst = st.gathered(i, j * K)  # its first cap's numbers in the list path
            last = dr.opaque(mi.UInt32, j0 + g - 1)
            values = []
            for t in range(r):  # the lane's caps j … j + r − 1 draw on, as the list does
                jt = dr.minimum(j + t, last)  # past the group: computed, not stored
                values.append(self._cap(scene, lane, lst,
                                        *(dr.gather(mi.Float, v, jt) for v in caps)))
            yield Wide(values, g)
        st.dim += b.m * K  # as the list path leaves the stream
        st.rng += mi.Int64(2 * b.m * K)


class DevicePatternIntegrator(_DeviceIntegrator):
    """One image of the device rung under the projector image ``projector_image``."""

    plugin = "device_pattern"

    def __init__(self, props=None):
        props = props if props is not None else mi.Properties()
        super().__init__(props)
        if "projector_image" not in props:
            raise InputError(f"{self.plugin}: parameter 'projector_image' (a texture) is "
                             "required")
        self.image = props["projector_image"]
        self.half = P.get(props, "projector_half_width_mm", self.rim, float, plugin=self.plugin,
                          what="a positive number [mm]", check=lambda v: v > 0)
        self.samples = P.get(props, "samples", 1, int, plugin=self.plugin,
                             what="an integer >= 1", check=lambda v: v >= 1)
        P.reject_unknown(props, plugin=self.plugin)

    def channel_names(self):
        return ["image"]

    def to_string(self):
        return (f"DevicePatternIntegrator[f={self.f} mm, mirror_scatters="
                f"{self.mirror_scatters}, samples={self.samples}]")

    def traverse(self, callback):
        callback.put("projector_image", self.image, mi.ParamFlags.NonDifferentiable)

    def prepare(self, scene, sensor, seed: int = 0, spp: int = 0):
        """The camera pass with ``samples`` camera samples per pixel sample (the table)."""
        p = super().prepare(scene, sensor, seed, spp)
        p.spp *= self.samples
        p.rows_per_block = max(1, min(p.height, self.block_samples // max(1, p.width * p.spp)))
        return p

    def channels(self, scene, cs):
        st, si, valid = cs.stream, cs.si, cs.valid
        ctx = mi.BSDFContext()
        bsdf = si.bsdf(cs.ray)
        _, _, e = self.calibration_of(scene)
        half = self.half
        kw = self._connection(scene)
        chain = scatter_chain(scene, si, bsdf, ctx, valid, st, self.mirror_scatters,
                              None if self.object_interreflection else kw["mirror_ptr"],
                              kw if self.vertex_mis else None, self._toward(scene, kw),
                              self.object_splits)
        uv, pdf_uv = self.image.sample_position(st.next_2d(), valid)
        q = mi.SurfaceInteraction3f()
        q.uv = uv
        t_val = self.image.eval_1(q, valid)
        px, py = -half + 2 * half * uv.x, -half + 2 * half * uv.y
        pdf_p = pdf_uv / (2 * half) ** 2
        val = transport(scene, si, bsdf, ctx, valid & (pdf_p > 0), chain, px, py,
                        self.direct, pdf_p, **kw)

        def light_at(qx, qy):  # the image at the vertices' own samples, and its density
            inside = (dr.abs(qx) < half) & (dr.abs(qy) < half)
            s = mi.SurfaceInteraction3f()
            s.uv = mi.Point2f((qx + half) / (2 * half), (qy + half) / (2 * half))
            t = self.image.eval_1(s, inside)
            pdf = self.image.pdf_position(s.uv, inside) / (2 * half) ** 2
            return dr.select(inside, e * t, 0.0), dr.select(inside, pdf, 0.0)
        yield (dr.select(pdf_p > 0, val * e * t_val / pdf_p, 0.0)
               + sampled_light(chain, light_at))


register(DeviceFieldIntegrator.plugin, DeviceFieldIntegrator)
register(DevicePatternIntegrator.plugin, DevicePatternIntegrator)
