"""The device rung rendered from the camera side: one pass for all m basis images, or one
pattern at a time from its projector image.

With a pinhole projector at the focal point of an ideal lens, the light leaving the lens is
a collimated beam along +z whose perpendicular irradiance at lens-plane point p is
E⊥·T(p) (T: the projector image). Every mirror point R(p) = (p, f − |p|²/4f) (eq. 3) scatters
that beam with the mirror's BSDF. The object point x therefore sees the mirror as an area
light: for a camera sample at x (box-filtered pixel, first hit),

    L(x → camera) = ∫ f_obj(x; R→x, camera)·cos_x · L_R · |n_R·d| / |R − x|² dA_R,
    L_R = f_r(R; beam, R→x)·cos(n_R, beam)·E⊥·T(p),   dA_R = dA_p / |n_R·z|,

an integral over the projector plane p. Sampling p with density q(p) [1/mm²] gives the
estimator

    f_obj·cos_x · M(R) · |n_R·d| / (|R − x|²·|n_R·z|) · E⊥·T(p) / q(p) · V(x, R) · V_beam(R),

with M = ``mi.BSDF.eval`` of the mirror (f_r times the cosine toward the beam), V the shadow
ray x → R (it must reach the mirror) and V_beam the beam's path from the lens plane up to R.
This is light transport of the *same* scene as the light tracer (:class:`DeviceScene`,
``ptracer``: projector → ideal lens → rough mirror → object → camera), direct light on the
object only, estimated from the other end: the tests check the two against each other.
The parallax (x ≠ F sees R(p) from another direction than F does) and the fall-off of the
mirror lobe off F are in it by construction.

- :class:`DeviceFieldIntegrator` (``device_field``): for every cap j, p uniform over the
  cap's image in the projector plane — a disk, because Φ is the stereographic projection
  and maps circles to circles (design notes) — with c(θ(p)) from the calibration, Latin-
  hypercube stratified like :mod:`simulator.reflectance_field`. Returns (H, W, m).
- :class:`DeviceConnectionRenderer`: one pattern at a time; p sampled from the projector
  image itself (``mi.Texture.sample_position``), what the projector emits.

Valid for the ideal lens (or the ``collimated`` rung); the faceted Fresnel lens bends rays
off the axis and needs the light tracer.

*Multiple scattering* (``mirror_scatters``, default ``optics.mirror_bounces`` = 3, the light
tracer's path length): the rough concave mirror also scatters light onto itself, and from
there to the object — from other directions than the pattern's (crosstalk; at α = 0.2 the
second mirror scatter adds ≈ 0.7 % under the uniform pattern and ≈ 2.6 % under an
outer-ring cap), and light the object sends up comes partly back (object → mirror → object:
≈ 0.5 % for a white probe). Per camera sample a random walk object → x1 → x2 … of BSDF
samples over any surface is drawn once, and every vertex x_k is connected to the beam like
the object: beam → R(p) → x_k → … → object, with the same p (estimator
``w_k·[f(x_k)·cos]·M(R)·|n·d|/(|R − x_k|²·|n·z|)·E⊥·T/q``, w_k the walk's sample weights).
Units: radiance [W/(sr·m²)] relative, as the
distant rung: calibrated unit radiance arrives at F as 1.
"""
from __future__ import annotations

import math

import numpy as np

from .reflectance_field import camera_samples, render_in_blocks, stratified_pair
from .render import check_spp_seed, pattern_seed, render_patterns
from .runtime import dr, mi


def _connect(scene, si, bsdf, ctx, valid, px, py, *, f: float, z_lens: float, mirror_ptr):
    """The estimator's geometry for projector-plane points (px, py) [mm], without E⊥·T/q."""
    rz = f - (px * px + py * py) / (4.0 * f)
    r = mi.Point3f(px, py, rz)
    d = r - si.p
    d = dr.normalize(d)
    f_obj = bsdf.eval(ctx, si, si.to_local(d), valid)[0]
    ok = valid & (f_obj > 0)
    si_m = scene.ray_intersect(si.spawn_ray(d), ok)
    ok &= si_m.is_valid() & (si_m.shape == mirror_ptr)
    down = mi.Vector3f(0.0, 0.0, -1.0)
    beam = si_m.spawn_ray(down)
    beam.maxt = dr.maximum(si_m.p.z - z_lens, 0.0) * 0.999
    ok &= ~scene.ray_test(beam, ok)
    n_m = si_m.sh_frame.n
    m_val = si_m.bsdf().eval(ctx, si_m, si_m.to_local(down), ok)[0]
    geo = dr.abs(dr.dot(n_m, d)) / (dr.square(si_m.t) * dr.maximum(dr.abs(n_m.z), 1e-6))
    return dr.select(ok, f_obj * m_val * geo, 0.0)


def _transport(scene, si, bsdf, ctx, ok, chain, px, py, **kw):
    """Light from projector-plane points (px, py) reaching the object point ``si``: directly
    (beam → R(p) → object) and through each vertex of the walk ``chain`` (beam → R(p) → x_k →
    … → object), without E⊥·T/q. ``kw``: ``f``, ``z_lens``, ``mirror_ptr`` of
    :func:`_connect`."""
    val = _connect(scene, si, bsdf, ctx, ok, px, py, **kw)
    for si_k, bsdf_k, w_k, ok_k in chain:
        val += w_k * _connect(scene, si_k, bsdf_k, ctx, ok & ok_k, px, py, **kw)
    return val


def _scatter_chain(scene, si, bsdf, ctx, valid, rng, n: int, first=None):
    """For multiple scattering: n − 1 BSDF samples from the object onward (a random walk over
    any surface: mirror or object). Returns ``[(x_k, bsdf_k, w_k, ok_k)]`` for k = 1 … n − 1:
    the k-th vertex (its ``wi`` points back along the chain), its BSDF, the product of the
    sample weights f·cos/pdf up to it, and its mask. Each vertex is then connected to the
    beam like the object is (:func:`_connect`), which gives the path space of the light
    tracer at ptracer depth 3 + n (ideal lens). ``first``: the 2-D sample of the first step
    (stratified over the pixel's samples by the caller), else random."""
    chain = []
    cur_si, cur_bsdf, w, ok = si, bsdf, mi.Float(1.0), valid
    for k in range(n - 1):
        u = first if (k == 0 and first is not None) else mi.Point2f(rng.next_float32(),
                                                                     rng.next_float32())
        bs, bw = cur_bsdf.sample(ctx, cur_si, rng.next_float32(), u, ok)
        ok = ok & (bs.pdf > 0) & mi.has_flag(bs.sampled_type, mi.BSDFFlags.Smooth)
        nxt = scene.ray_intersect(cur_si.spawn_ray(cur_si.to_world(bs.wo)), ok)
        ok &= nxt.is_valid()
        w = dr.select(ok, w * bw[0], 0.0)
        dr.eval(nxt, ok, w)
        cur_si, cur_bsdf = nxt, nxt.bsdf()
        chain.append((cur_si, cur_bsdf, w, ok))
    return chain


def _check_scatters(n):
    if not (isinstance(n, int) and 1 <= n <= 8):
        raise ValueError(f"mirror_scatters must be an integer in [1, 8], got {n!r}")


def _check_device_scene(scene):
    if getattr(scene, "rung", None) not in ("device", "collimated"):
        raise TypeError("expected a simulator.scene.DeviceScene")
    if not hasattr(scene, "mirror"):
        raise TypeError("expected a simulator.scene.DeviceScene")
    if scene.rung == "device" and scene.optics.lens != "ideal":
        raise ValueError("the camera-side device renderer assumes the ideal lens; the faceted "
                         "lens needs the light tracer (simulator.render.Renderer)")
    if scene.max_depth != 2:
        raise ValueError("the camera-side device renderer computes direct light (max_depth 2)")


class DeviceFieldIntegrator(mi.SamplingIntegrator):
    """The m basis images of a :class:`simulator.scene.DeviceScene` in one camera pass."""

    def __init__(self, props=None):
        super().__init__(props if props is not None else mi.Properties())
        self.device = None
        self.cap_samples = 1
        self.mirror_scatters = 1

    def set_device(self, device_scene, *, cap_samples: int = 1, mirror_scatters=None):
        _check_device_scene(device_scene)
        if mirror_scatters is None:
            mirror_scatters = device_scene.optics.mirror_bounces
        _check_scatters(mirror_scatters)
        self.mirror_scatters = mirror_scatters
        if device_scene.projector is not None:
            raise ValueError("the one-pass device renderer models an ideal projector; with a "
                             "projector model (gamma, quantisation) render per pattern")
        if not (isinstance(cap_samples, int) and cap_samples >= 1):
            raise ValueError(f"cap_samples must be an integer >= 1, got {cap_samples!r}")
        self.device = device_scene
        self.cap_samples = cap_samples
        return self

    def aov_names(self):
        return [] if self.device is None else [f"basis_{j:03d}"
                                               for j in range(self.device.basis.m)]

    def to_string(self):
        return "DeviceFieldIntegrator[]"

    def render(self, scene, sensor=0, seed=0, spp=0, develop=True, evaluate=True):
        if self.device is None:
            raise RuntimeError("DeviceFieldIntegrator: call set_device(device_scene) first")
        if scene is not self.device.scene:
            raise ValueError("DeviceFieldIntegrator renders the mi.Scene of its DeviceScene")
        return render_in_blocks(self._render_block, scene, sensor, seed, spp,
                                self.device.basis.m)

    def _render_block(self, scene, sensor, seed, spp, r0, r1, w, h):
        dev = self.device
        b, g = dev.basis, dev.geometry
        f = g.focal_length_mm
        si, ray, rng, pix, s_idx, valid, lhs = camera_samples(scene, sensor, seed, spp,
                                                               r0, r1, w, h)
        ctx = mi.BSDFContext()
        bsdf = si.bsdf(ray)
        cal = dev.calibration
        cal_c = mi.Float(cal.factor.astype(np.float32))
        t0, dt, nc = float(cal.theta[0]), float(cal.theta[1] - cal.theta[0]), cal.theta.size
        e = float(cal.beam_irradiance)
        r_lo, r_hi = g.hole_radius_mm, min(g.rim_radius_mm, 2 * f * math.tan(b.theta_max / 2))
        mirror_ptr = mi.ShapePtr(dev.mirror)
        # the walk object → x1 → … is sampled once per camera sample and shared by all caps
        chain = _scatter_chain(scene, si, bsdf, ctx, valid, rng, self.mirror_scatters,
                               first=mi.Point2f(*stratified_pair(rng, pix, s_idx, spp, lhs,
                                                                 f"walk:{seed}:{r0}")))
        a = 0.5 * b.delta
        K = self.cap_samples
        channels = []
        for j in range(b.m):
            tj, pj = float(b.theta[j]), float(b.phi[j])
            rho1 = 2 * f * math.tan((tj - a) / 2)  # signed: a cap over the axis is a disk too
            rho2 = 2 * f * math.tan(min(tj + a, math.pi - 1e-6) / 2)
            rc, rad = 0.5 * (rho1 + rho2), 0.5 * (rho2 - rho1)
            cx, cy, radius, area = (mi.Float(v) for v in (rc * math.cos(pj), rc * math.sin(pj),
                                                          rad, math.pi * rad * rad))
            dr.make_opaque(cx, cy, radius, area)  # one kernel for all caps
            ch = mi.Float(0.0)
            for k in range(K):
                u1, u2 = stratified_pair(rng, pix, s_idx, spp, lhs, f"dcap{j}:{k}:{seed}:{r0}")
                q = mi.warp.square_to_uniform_disk_concentric(mi.Point2f(u1, u2))
                px, py = cx + radius * q.x, cy + radius * q.y
                rho = dr.sqrt(px * px + py * py)
                ok = valid & (rho >= r_lo) & (rho <= r_hi)
                theta = 2.0 * dr.atan(rho / (2.0 * f))
                x = dr.clip((theta - t0) / dt, 0.0, nc - 1.000001)
                i0 = mi.UInt32(dr.floor(x))
                fr = x - mi.Float(i0)
                c = (dr.gather(mi.Float, cal_c, i0) * (1 - fr)
                     + dr.gather(mi.Float, cal_c, dr.minimum(i0 + 1, nc - 1)) * fr)
                val = _transport(scene, si, bsdf, ctx, ok, chain, px, py, f=f,
                                 z_lens=dev.optics.lens_z_mm, mirror_ptr=mirror_ptr)
                val = val * (c * e * area / K)
                ch = ch + dr.block_sum(val, spp) / spp
                dr.eval(ch, rng)
            channels.append(np.array(ch))
        img = np.stack(channels, axis=-1)
        return img.reshape(r1 - r0, w, b.m)


mi.register_integrator("device_field", lambda props: DeviceFieldIntegrator(props))


class DeviceFieldRenderer:
    """The basis series of a :class:`simulator.scene.DeviceScene` in one camera pass
    (the device rung's counterpart of :class:`simulator.reflectance_field.OnePassRenderer`)."""

    def __init__(self, scene, *, spp: int = 64, seed: int = 0, cap_samples: int = 1,
                 mirror_scatters=None):
        check_spp_seed(spp, seed)
        self.scene = scene
        self.spp = spp
        self.seed = seed
        self.integrator = DeviceFieldIntegrator().set_device(
            scene, cap_samples=cap_samples, mirror_scatters=mirror_scatters)

    def render_basis(self) -> np.ndarray:
        """The m basis images, (m, H, W) float32 [W/(sr·m²)] per unit calibrated cap radiance."""
        t = self.integrator.render(self.scene.scene, seed=self.seed, spp=self.spp)
        dr.sync_thread()
        return np.moveaxis(np.array(t, dtype=np.float32), -1, 0)

    def describe(self) -> dict:
        return {"renderer": "device field (camera side, mirror connection, one pass)",
                "mirror_scatters": self.integrator.mirror_scatters,
                "spp": self.spp, "seed": self.seed,
                "cap_samples": self.integrator.cap_samples, "variant": mi.variant(),
                "mitsuba": mi.__version__, "drjit": dr.__version__}


class DeviceConnectionRenderer:
    """Images of a :class:`simulator.scene.DeviceScene` under patterns, from the camera side.

    For each camera sample, ``samples`` projector-plane points are drawn from the projector
    image (what :meth:`DeviceScene.projector_image` shows, calibration and projector model
    included), Latin-hypercube stratified over the pixel's samples; same interface as
    :class:`simulator.render.Renderer`.
    """

    def __init__(self, scene, *, spp: int = 64, seed: int = 0, samples: int = 1,
                 mirror_scatters=None):
        check_spp_seed(spp, seed)
        _check_device_scene(scene)
        if mirror_scatters is None:
            mirror_scatters = scene.optics.mirror_bounces
        _check_scatters(mirror_scatters)
        self.mirror_scatters = mirror_scatters
        if not (isinstance(samples, int) and samples >= 1):
            raise ValueError(f"samples must be an integer >= 1, got {samples!r}")
        self.scene = scene
        self.spp = spp
        self.seed = seed
        self.samples = samples
        from .render import RenderStats
        self.stats = RenderStats()
        self._tex = None

    def render_one(self, pattern) -> np.ndarray:
        """Image (H, W) float32 [W/(sr·m²)] of the scene under one pattern."""
        import time
        t0 = time.perf_counter()
        img = self._render(pattern)
        self.stats.images += 1
        self.stats.seconds += time.perf_counter() - t0
        return img

    def _render(self, pattern) -> np.ndarray:
        dev = self.scene
        img = dev.projector_image(pattern)
        if not np.any(img > 0):
            raise ValueError(f"pattern {pattern.name!r} is zero everywhere: nothing to render")
        if self._tex is None:
            self._tex = mi.load_dict({"type": "bitmap", "bitmap": mi.Bitmap(img[..., None]),
                                      "raw": True, "filter_type": "nearest",
                                      "wrap_mode": "clamp"})
            self._tex_params = mi.traverse(self._tex)
        else:  # update in place: the compiled kernels are reused across patterns
            self._tex_params["data"] = mi.TensorXf(np.ascontiguousarray(img[..., None]))
            self._tex_params.update()
        tex = self._tex
        g = dev.geometry
        f = g.focal_length_mm
        half = dev.raster.half_width_mm
        e = float(dev.calibration.beam_irradiance)
        mirror_ptr = mi.ShapePtr(dev.mirror)

        def block(scene, sensor, seed, spp, r0, r1, w, h):
            si, ray, rng, pix, s_idx, valid, lhs = camera_samples(scene, sensor, seed, spp,
                                                                   r0, r1, w, h)
            ctx = mi.BSDFContext()
            bsdf = si.bsdf(ray)
            acc = mi.Float(0.0)
            for k in range(self.samples):
                chain = _scatter_chain(
                    scene, si, bsdf, ctx, valid, rng, self.mirror_scatters,
                    first=mi.Point2f(*stratified_pair(rng, pix, s_idx, spp, lhs,
                                                      f"walk:{k}:{seed}:{r0}")))
                u1, u2 = stratified_pair(rng, pix, s_idx, spp, lhs, f"pat:{k}:{seed}:{r0}")
                uv, pdf_uv = tex.sample_position(mi.Point2f(u1, u2), valid)
                q = mi.SurfaceInteraction3f()
                q.uv = uv
                t_val = tex.eval_1(q, valid)
                px = -half + 2 * half * uv.x
                py = -half + 2 * half * uv.y
                pdf_p = pdf_uv / (2 * half) ** 2
                val = _transport(scene, si, bsdf, ctx, valid & (pdf_p > 0), chain, px, py,
                                 f=f, z_lens=dev.optics.lens_z_mm, mirror_ptr=mirror_ptr)
                val = dr.select(pdf_p > 0, val * e * t_val / pdf_p, 0.0) / self.samples
                acc = acc + dr.block_sum(val, spp) / spp
                dr.eval(acc, rng)
            return np.array(acc).reshape(r1 - r0, w, 1)

        out = render_in_blocks(block, dev.scene, dev.sensor, pattern_seed(self.seed, pattern.name),
                               self.spp, 1)
        return np.array(out, dtype=np.float32)[..., 0]

    def render(self, patterns, progress=None) -> np.ndarray:
        """Images under each pattern, stacked (k, H, W) float32. ``progress(1)`` per image."""
        return render_patterns(self, patterns, progress)

    def describe(self) -> dict:
        return {"renderer": "device connection (camera side, projector image sampled)",
                "mirror_scatters": self.mirror_scatters,
                "spp": self.spp, "seed": self.seed, "samples": self.samples,
                "variant": mi.variant(), "mitsuba": mi.__version__, "drjit": dr.__version__}
