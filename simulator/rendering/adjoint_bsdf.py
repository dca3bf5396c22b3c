"""The adjoint of a normal-mapped BSDF, for the light tracer (registered as ``adjoint``).

Mitsuba's ``normalmap`` and ``bumpmap`` evaluate their nested BSDF in the perturbed frame
(normal n_p) in both transport modes, and the BSDF's value includes the cosine of its
*outgoing* argument. In radiance mode (the camera side, ``path``, ``direct``: ω_o toward
the light) that is the definition, L = ∫ f·|ω_l·n_p|·L_i dω_l. In importance mode
(``ptracer``: ω_o toward the camera) it is the cosine of the camera's direction, and
Mitsuba's ``ptracer`` corrects only for the mesh's own shading normal (Veach's factor
|cos θ_i·ω_o·n_g| / |cos θ_o·ω_i·n_g| in the shading frame), not for the perturbation inside
the BSDF. A light-traced surface point lit from ω_l and seen from ω_c then carries
f·|ω_c·n_p| per unit geometric flux where the radiance definition gives
f·|ω_l·n_p|·|ω_c·n_g|/|ω_l·n_g| (E. Veach, "Non-symmetric scattering in light transport
algorithms", 1996; thesis 1997, §5.3): per pixel the light tracer is off by
|ω_l·n_g|/|ω_l·n_p| — at the outer ring (θ_l ≈ 81°) and the board's 2° RMS tilt ±20 % per
pixel, a few per cent on a class mean of a few dozen pixels.

``adjoint`` wraps a reflecting BSDF and makes its importance mode the adjoint of its
radiance mode. Radiance mode is the nested BSDF unchanged; importance mode evaluates the
nested BSDF in radiance mode with the two directions exchanged:

    f*(ω_i → ω_o) = f_R(ω_o → ω_i) · |cos θ_o| / |cos θ_i|

(cosines in the mesh's shading frame), so that after ``ptracer``'s own factor a light path
carries f_R(ω_o → ω_i)·|ω_o·n_g|/|ω_i·n_g|, Veach's adjoint BSDF. Sampling keeps the nested
BSDF's importance-mode directions and their pdf; the weight is f*/pdf, and for a delta
lobe (no density to evaluate) the nested weight times |cos θ_o| / |cos θ_i| (a mirror
direction makes the two perturbed cosines equal; the normal map's shadow-terminator factor
stays on the sampled direction there). Transmission is refused (its radiance scaling by η²
differs between the modes, which the exchange does not model).

Where the normal map flips invalid normals (``flip_invalid_normals``, Mitsuba's default) the
nested sampler flips by ω_i and the exchanged evaluation by ω_o, so a sliver of directions
(above the mesh's horizon, below the perturbed one) has an adjoint value the sampler never
draws: measured at the BSDF, 0.1–0.3 % of the mean sample weight at a 2° tilt (0.8–1.5 % at
10°). It affects only the light tracer's sampled bounces off the object (the object's own
light), not its connection to the camera.

:func:`wrap` applies it where a BSDF needs it (a normal or bump map anywhere in it):
:func:`catadioptric.scenes.mesh.mitsuba_mesh` does, for every object.

.. list-table:: Parameters
   :header-rows: 1

   * - name
     - type
     - meaning
   * - ``bsdf``
     - BSDF
     - the nested, reflecting BSDF (a ``normalmap``, a ``bumpmap``, or one that holds them)
"""
from __future__ import annotations

from ..errors import InputError
from ..runtime import bsdf_registered, dr, mi, register_bsdf

PLUGIN = "adjoint"

#: BSDF types whose importance mode is not the adjoint of their radiance mode.
NON_SYMMETRIC = ("normalmap", "bumpmap")


def register() -> str:
    """Register ``adjoint`` for the active variant (once per variant); return the name."""
    if bsdf_registered(PLUGIN):
        return PLUGIN

    class Adjoint(mi.BSDF):
        """Radiance mode: the nested BSDF; importance mode: its adjoint (module docstring)."""

        def __init__(self, props):
            mi.BSDF.__init__(self, props)
            if "bsdf" not in props:
                raise InputError("adjoint: a nested BSDF 'bsdf' is required")
            self.nested = props["bsdf"]
            flags = self.nested.flags()
            if mi.has_flag(flags, mi.BSDFFlags.Transmission):
                raise InputError("adjoint: the nested BSDF transmits; only reflecting BSDFs "
                                 "are supported (the exchange of directions ignores η²)")
            self.m_flags = flags
            self.m_components = [self.nested.flags(i)
                                 for i in range(self.nested.component_count())]

        def _adjoint(self, ctx, si, wo, active):
            radiance = mi.BSDFContext(mi.TransportMode.Radiance, ctx.type_mask, ctx.component)
            swapped = mi.SurfaceInteraction3f(si)
            swapped.wi = wo
            value = self.nested.eval(radiance, swapped, si.wi, active)
            cos_i = mi.Frame3f.cos_theta(si.wi)
            cos_o = mi.Frame3f.cos_theta(wo)
            # reflection only: both directions on one side of the mesh's shading frame (the
            # exchanged evaluation checks only its outgoing one, here ω_i)
            ok = active & (cos_i * cos_o > 0)
            return dr.select(ok, value * dr.abs(cos_o) / dr.abs(cos_i), 0.0)

        def eval(self, ctx, si, wo, active=True):
            if ctx.mode == mi.TransportMode.Importance:
                return self._adjoint(ctx, si, wo, active)
            return self.nested.eval(ctx, si, wo, active)

        def sample(self, ctx, si, sample1, sample2, active=True):
            bs, weight = self.nested.sample(ctx, si, sample1, sample2, active)
            if ctx.mode != mi.TransportMode.Importance:
                return bs, weight
            cos_i = mi.Frame3f.cos_theta(si.wi)
            cos_o = mi.Frame3f.cos_theta(bs.wo)
            ok = active & (cos_i * cos_o > 0)
            # a smooth lobe: the adjoint's value over the nested sampler's density; a delta
            # lobe has no density: its own weight times the shading-frame factor (a mirror
            # direction makes the two perturbed cosines equal)
            smooth = dr.select(bs.pdf > 0, self._adjoint(ctx, si, bs.wo, ok) / bs.pdf, 0.0)
            delta = weight * dr.abs(cos_o) / dr.abs(cos_i)
            is_delta = mi.has_flag(bs.sampled_type, mi.BSDFFlags.Delta)
            return bs, dr.select(ok, dr.select(is_delta, delta, smooth), 0.0)

        def pdf(self, ctx, si, wo, active=True):
            return self.nested.pdf(ctx, si, wo, active)

        def eval_pdf(self, ctx, si, wo, active=True):
            if ctx.mode == mi.TransportMode.Importance:
                return self._adjoint(ctx, si, wo, active), self.nested.pdf(ctx, si, wo, active)
            return self.nested.eval_pdf(ctx, si, wo, active)

        def traverse(self, callback):
            callback.put("nested", self.nested, mi.ParamFlags.NonDifferentiable)

        def to_string(self):
            return f"Adjoint[\n  nested = {self.nested}\n]"

    return register_bsdf(PLUGIN, Adjoint)


def needs_adjoint(spec: dict) -> bool:
    """Whether the BSDF dict ``spec`` holds a :data:`NON_SYMMETRIC` BSDF at any depth."""
    if not isinstance(spec, dict):
        return False
    if spec.get("type") in NON_SYMMETRIC:
        return True
    return any(needs_adjoint(v) for v in spec.values() if isinstance(v, dict))


def wrap(spec: dict):
    """The loaded BSDF of dict ``spec``: wrapped in ``adjoint`` where :func:`needs_adjoint`
    and it reflects only, else as Mitsuba loads it (a transmitting normal-mapped BSDF stays
    non-symmetric: the light tracer is not the camera side's adjoint there)."""
    bsdf = mi.load_dict(spec)
    if not needs_adjoint(spec) or mi.has_flag(bsdf.flags(), mi.BSDFFlags.Transmission):
        return bsdf
    return mi.load_dict({"type": register(), "bsdf": bsdf})


__all__ = ["NON_SYMMETRIC", "PLUGIN", "needs_adjoint", "register", "wrap"]
