"""The base of every camera-side integrator of the project: one pass over the film in blocks
of rows, many channels per pass, bitwise reproducible.

:class:`CameraPassIntegrator` owns what Mitsuba's own Python integrators do in
``prepare``/``sample_rays`` (``mitsuba/python/ad/integrators/common.py``), with two
differences that make its images reproducible bit for bit:

- *samples keyed by the global sample index* (:class:`~.sampling.SampleStream`): the image
  does not depend on the block size, on thread timing, or on a crop window;
- *an ordered per-pixel sum*: the spp samples of a pixel are reduced by
  ``dr.block_sum(..., mode="evaluated")`` (a fixed order) and written to their own pixels,
  where Mitsuba's film splats them with atomic adds (whose order follows thread timing:
  identical renders then differ in the last bits of a few pixels).

What it takes from the sensor: the film size and crop window, the sample count (``spp=0``)
and the *kind* of sampler (independent or stratified; :func:`~.sampling.sampler_kind`), and
the rays (``sensor.sample_ray`` and its weight). The reconstruction filter must be ``box``
(the pixel is the integration domain of every estimate here): any other is refused with an
error. The result stays on the device until the end: an ``mi.TensorXf`` (H, W, C), one
channel per :meth:`channel_names`, in the units of the subclass's estimate.

Subclasses implement :meth:`channels` (a generator of per-sample values: one channel, a
list of channels that are then evaluated in one kernel, or a :class:`Wide` array of several
channels with a lane per camera sample and channel, whose code is traced once for all of
them — where a list traces each channel's code anew, which at low spp costs more than the
kernels run) and :meth:`channel_names`.

.. pluginparameters::

 * - block_samples
   - |int|
   - Camera samples per block of rows (bounds memory: a few hundred bytes per sample and
     channel). The image does not depend on it. (Default: 2²⁰)
"""
from __future__ import annotations

import dataclasses

from ...errors import InputError
from ...runtime import dr, mi
from .sampling import SampleStream, sampler_kind

#: Default camera samples per block.
BLOCK_SAMPLES = 1 << 20
#: The most lanes (camera samples × channels) of one wide kernel (:class:`Wide`) that an
#: integrator sizes its groups of channels for: its output is one float per lane (64 MiB).
WIDE_LANES = 1 << 24
#: ``wide = "auto"`` renders a block wide when it holds at most this many camera samples:
#: there tracing a list of channels costs more than what a wide kernel adds — its lanes
#: gather the camera sample's data, which outweighs the tracing above this size
#: (docs/benchmarks.md, "Measurements behind the code's defaults").
WIDE_MAX_SAMPLES = 1 << 17


def wide_setting(v):
    """A ``wide`` parameter: true, false or ``"auto"``."""
    if isinstance(v, bool) or v == "auto":
        return v
    raise TypeError(v)


def use_wide(setting, cs) -> bool:
    """Whether a block of camera samples ``cs`` is rendered wide (``setting``: true, false
    or ``"auto"``, :data:`WIDE_MAX_SAMPLES`)."""
    return setting if isinstance(setting, bool) else cs.n <= WIDE_MAX_SAMPLES


@dataclasses.dataclass
class Pass:
    """One prepared rendering pass: what :meth:`CameraPassIntegrator.prepare` returns."""

    sensor: object
    seed: int
    spp: int
    stratified: bool
    width: int  # crop size [px]
    height: int
    offset: tuple  # crop offset [px]
    film_width: int
    rows_per_block: int

    def blocks(self):
        """Row ranges [r0, r1) of the crop window, at most ``rows_per_block`` rows each."""
        for r0 in range(0, self.height, self.rows_per_block):
            yield r0, min(self.height, r0 + self.rows_per_block)


@dataclasses.dataclass
class CameraSamples:
    """The camera samples of one block: rays, first hits and their random numbers."""

    ray: object
    weight: object  # the sensor's ray weight
    si: object  # first surface interaction
    valid: object
    stream: SampleStream
    spp: object  # samples per pixel (opaque mi.UInt32; the integer: stream.spp)
    n: int  # samples in the block

    def lanes(self, count: int):
        """(i, j): for ``count`` channels evaluated in one wide kernel (:class:`Wide`), the
        camera sample i and the channel j of each lane ℓ = (q·count + j)·spp + s (q the
        block's pixel, s its sample): a pixel's lanes of one channel are consecutive, so
        that one reduction over spp gives pixel q's channel j at q·count + j."""
        spp, cnt = dr.opaque(mi.UInt32, self.stream.spp), dr.opaque(mi.UInt32, count)
        ell = dr.arange(mi.UInt32, self.n * count)
        s = ell % spp
        t = ell // spp
        return (t // cnt) * spp + s, t % cnt


@dataclasses.dataclass
class Wide:
    """``count`` consecutive channels as wide arrays, one lane per camera sample and group
    of r = len(``values``) channels, in the order of :meth:`CameraSamples.lanes` over
    ⌈count/r⌉ groups: ``values[t]`` of lane group u is channel u·r + t (those ≥ count are
    dropped). Their code is traced once for all the channels (r channels' worth), where a
    list traces each; the r channels of a lane share its per-sample work. Yielded by
    :meth:`CameraPassIntegrator.channels` like a list."""

    values: list
    count: int

    @property
    def groups(self) -> int:
        return -(-self.count // len(self.values))


def camera_samples(scene, p: Pass, r0: int, r1: int) -> CameraSamples:
    """Rays through the pixels of crop rows [r0, r1) (``spp`` per pixel, box filter) and their
    first intersections."""
    n = (r1 - r0) * p.width * p.spp
    # the image's sizes and the block's first row enter the kernels as opaque values, not
    # literals: one compiled kernel serves every resolution, spp and block (a new machine's
    # empty kernel cache otherwise compiles each anew; the values, hence the bits, are the
    # same)
    w, spp, row0, fw, ox, oy = (dr.opaque(mi.UInt32, v) for v in (
        p.width, p.spp, r0, p.film_width, p.offset[0], p.offset[1]))
    # Dr.Jit turns a division by a literal into a product with its float32 reciprocal: the
    # same product, with an opaque reciprocal, keeps the bits
    inv_w, inv_h = dr.opaque(mi.Float, 1.0 / p.width), dr.opaque(mi.Float, 1.0 / p.height)
    idx = dr.arange(mi.UInt32, n)
    local = idx // spp
    s = idx % spp
    x = local % w
    y = local // w + row0
    pixel = (y + oy) * fw + (x + ox)
    stream = SampleStream(pixel, s, spp=p.spp, seed=p.seed, stratified=p.stratified)
    j = stream.pixel_offset()
    pos = mi.Point2f((mi.Float(x) + j.x) * inv_w, (mi.Float(y) + j.y) * inv_h)
    ray, weight = p.sensor.sample_ray(0.0, 0.5, pos, mi.Point2f(0.5))
    weight = mi.Float(weight[0])  # mono: the sensor's importance weight (1 for our cameras)
    si = scene.ray_intersect(ray)
    valid = si.is_valid()
    dr.eval(si, valid, weight)
    return CameraSamples(ray, weight, si, valid, stream, spp, n)


class CameraPassIntegrator(mi.SamplingIntegrator):
    """Base class (module docstring)."""

    def __init__(self, props=None):
        props = props if props is not None else mi.Properties()
        super().__init__(props)
        self.block_samples = int(props.get("block_samples", BLOCK_SAMPLES))
        if self.block_samples < 1:
            raise InputError(f"block_samples must be >= 1, got {self.block_samples}")

    # -- to implement ----------------------------------------------------------------------
    def channel_names(self) -> list[str]:
        raise NotImplementedError

    def channels(self, scene, cs: CameraSamples):
        """Yield per-sample ``mi.Float`` values in the order of :meth:`channel_names`: one
        channel at a time, or a list of channels evaluated together in one kernel (each
        item is reduced and stored before the next is asked for)."""
        raise NotImplementedError

    def check_scene(self, scene) -> None:
        """Raise ``ValueError`` where ``scene`` does not fit this integrator."""

    # -- Mitsuba interface -----------------------------------------------------------------
    def aov_names(self):
        return self.channel_names()

    def prepare(self, scene, sensor, seed: int = 0, spp: int = 0) -> Pass:
        """The pass for ``sensor``: film and crop, spp (the sensor sampler's count when 0),
        the sampler kind, the block size; checks the reconstruction filter."""
        if isinstance(sensor, int):
            sensor = scene.sensors()[sensor]
        film = sensor.film()
        rf = film.rfilter()
        if not rf.is_box_filter():
            raise InputError(f"{type(self).__name__}: the film's reconstruction filter "
                             f"({rf.class_name()}) is not supported; use "
                             "{'type': 'box'} (each estimate integrates over its pixel)")
        sampler = sensor.sampler()
        spp = int(spp) or int(sampler.sample_count())
        if spp < 1:
            raise InputError(f"spp must be >= 1, got {spp}")
        w, h = (int(v) for v in film.crop_size())
        fw = int(film.size()[0])
        off = tuple(int(v) for v in film.crop_offset())
        rows = max(1, min(h, self.block_samples // max(1, w * spp)))
        seed = int(seed[0] if hasattr(seed, "__len__") else seed)
        return Pass(sensor, seed, spp, sampler_kind(sampler) == "stratified", w, h, off, fw,
                    rows)

    def render(self, scene, sensor=0, seed=0, spp=0, develop=True, evaluate=True):
        return self.render_rows(scene, sensor, seed, spp)

    def render_rows(self, scene, sensor=0, seed=0, spp=0, rows=None):
        """The image of crop rows ``rows = (r0, r1)`` (all rows when None): an
        ``mi.TensorXf`` (r1 − r0, W, C), bit for bit those rows of the whole image."""
        self.check_scene(scene)
        p = self.prepare(scene, sensor, seed, spp)
        lo, hi = (0, p.height) if rows is None else (int(rows[0]), int(rows[1]))
        if not 0 <= lo < hi <= p.height:
            raise InputError(f"rows must lie in [0, {p.height}], got {rows!r}")
        names = self.channel_names()
        c = len(names)
        out = dr.zeros(mi.Float, p.width * (hi - lo) * c)
        for r0, r1 in p.blocks():
            r0, r1 = max(r0, lo), min(r1, hi)
            if r0 >= r1:
                continue
            cs = camera_samples(scene, p, r0, r1)
            first = (r0 - lo) * p.width
            pix = dr.arange(mi.UInt32, (r1 - r0) * p.width) + first
            count = 0
            for item in self.channels(scene, cs):
                if isinstance(item, Wide):
                    count = self._reduce_wide(item, cs, p, out, first, count, c)
                    continue
                group = list(item) if isinstance(item, (list, tuple)) else [item]
                if count + len(group) > c:
                    raise RuntimeError(f"{type(self).__name__} yielded more channels than "
                                       f"its {c} names")
                # a group of channels is evaluated in one kernel: what they share (the first
                # hit's textures and shading frame) is traced once and computed once
                weighted = [v * cs.weight for v in group]
                dr.eval(*weighted, cs.stream.state())
                inv_spp = dr.opaque(mi.Float, 1.0 / p.spp)  # as the literal division did
                for v in weighted:
                    px = dr.block_sum(v, p.spp, mode="evaluated") * inv_spp
                    dr.scatter(out, px, pix * c + count)
                    count += 1
                dr.eval(out)
            if count != c:
                raise RuntimeError(f"{type(self).__name__} yielded {count} channels, "
                                   f"expected {c}")
        return mi.TensorXf(out, (hi - lo, p.width, c))

    def _reduce_wide(self, item: Wide, cs: CameraSamples, p: Pass, out, first: int,
                     count: int, c: int) -> int:
        """Store a :class:`Wide` item's channels (the sensor weight applied, each pixel's
        spp lanes summed in order: the same ordered reduction as a list's), all its values
        evaluated in one kernel; returns the channels stored so far."""
        g, r, u = item.count, len(item.values), item.groups
        if count + g > c:
            raise RuntimeError(f"{type(self).__name__} yielded more channels than its {c} "
                               "names")
        i, _ = cs.lanes(u)
        w = dr.gather(mi.Float, cs.weight, i)
        vs = [v * w for v in item.values]
        dr.eval(*vs)
        inv_spp = dr.opaque(mi.Float, 1.0 / p.spp)
        t = dr.arange(mi.UInt32, (dr.width(vs[0]) // p.spp))
        groups = dr.opaque(mi.UInt32, u)
        base = dr.opaque(mi.UInt32, first * c + count)
        for k, v in enumerate(vs):
            px = dr.block_sum(v, p.spp, mode="evaluated") * inv_spp
            ch = (t % groups) * r + k
            dr.scatter(out, px, base + (t // groups) * c + ch, ch < g)
        dr.eval(out)
        return count + g

    def to_string(self):
        return f"{type(self).__name__}[channels={len(self.channel_names())}]"


def register(name: str, cls) -> None:
    """Register ``cls`` with Mitsuba as integrator ``name`` (``mi.load_dict({"type": name})``)."""
    mi.register_integrator(name, lambda props: cls(props))
