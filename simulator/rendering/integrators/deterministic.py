"""``deterministic``: any Mitsuba sampling integrator (``direct``, ``path``, …) rendered with
the layer's global-index samples and an ordered per-pixel sum (:mod:`.base`).

``mi.render`` with Mitsuba's own integrators splats the spp samples of a pixel into the film
with atomic float additions; when two threads add to one pixel (at the edges of the
threads' work items) the order, hence the last bits, follow thread timing: two identical
renders then differ in a few pixels (measured: 4–11 of 69 120 values, relative 1e-8). Here
the nested integrator's ``sample()`` is called on the layer's camera rays with a sampler
that draws from the camera sample's :class:`~.sampling.SampleStream`, and the pixel sums
are ordered: the same seed gives the same bits, for any block size.

A symbolic loop (``path``) is traced once, so all its iterations would take one dimension
of a stratified stream and reuse its strata from one bounce to the next (a biased
estimate); with a stratified sensor sampler such integrators are therefore run with
evaluated loops (``JitFlag.SymbolicLoops`` off: every bounce is traced, and takes its own
dimensions), which is slower. ``direct`` has no loop.

.. pluginparameters::

 * - integrator
   - |integrator|
   - The Mitsuba integrator whose ``sample()`` estimates each camera sample's radiance.
 * - block_samples
   - |int|
   - See :mod:`.base`.
"""
from __future__ import annotations

from ...errors import InputError
from ...runtime import dr, mi
from . import props as P
from .base import CameraPassIntegrator, register
from .sampling import make_stream_sampler

PLUGIN = "deterministic"

StreamSampler = make_stream_sampler()


class DeterministicIntegrator(CameraPassIntegrator):
    """Wraps a Mitsuba sampling integrator (module docstring)."""

    def __init__(self, props=None):
        props = props if props is not None else mi.Properties()
        super().__init__(props)
        inner = [v for k, v in props.items() if isinstance(v, mi.Integrator)]
        if "integrator" in props:
            inner = [props["integrator"]]
        if len(inner) != 1 or not isinstance(inner[0], mi.SamplingIntegrator):
            raise InputError(f"{PLUGIN}: needs exactly one nested sampling integrator "
                             "(parameter 'integrator', e.g. {'type': 'direct'})")
        self.inner = inner[0]
        self.loop_free = self.inner.class_name() in ("DirectIntegrator",)
        self.sampler = StreamSampler()
        P.reject_unknown(props, plugin=PLUGIN)

    def channel_names(self):
        return ["image"]

    def to_string(self):
        return f"DeterministicIntegrator[{self.inner.class_name()}]"

    def channels(self, scene, cs):
        self.sampler.stream = cs.stream
        ray = mi.RayDifferential3f(cs.ray)
        evaluated = cs.stream.stratified and not self.loop_free
        with dr.scoped_set_flag(dr.JitFlag.SymbolicLoops, not evaluated):
            spec, _, _ = self.inner.sample(scene, self.sampler, ray, None, mi.Bool(True))
            value = mi.Float(spec[0])
            if evaluated:
                dr.eval(value, cs.stream.state())
        yield value


register(PLUGIN, DeterministicIntegrator)
