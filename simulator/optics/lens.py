"""The ideal thin lens as a Mitsuba BSDF (registered as ``ideal_lens``).

A ray that crosses the lens plane at (x, y) [mm] with slope u = d_xy/|d_z| leaves it with
slope u' = u − (x, y)/f_L (the paraxial thin-lens law, exact here by construction), so every
ray from the focal point leaves parallel to the optical axis: this is what the device's
Fresnel lens is meant to do for the projector at its focal point (design notes,
"Fresnel lens"). The lens is centred on the world z axis and its plane must be
perpendicular to it; it is non-absorbing and has no Fresnel reflection (the faceted mesh
in :mod:`catadioptric.simulator.optics.fresnel_lens` measures what this hides). Radiance along a ray is
unchanged (weight 1): an ideal lens conserves étendue.

Registered under ``ideal_lens``, not ``thinlens``, which is Mitsuba's thin-lens *sensor*.
"""
from __future__ import annotations

from ..errors import InputError
from ..runtime import bsdf_registered, dr, mi, register_bsdf

PLUGIN = "ideal_lens"


def register() -> str:
    """Register ``ideal_lens`` for the active variant (once per variant); return the name."""
    if bsdf_registered(PLUGIN):
        return PLUGIN

    class IdealLens(mi.BSDF):
        """Delta transmission that bends rays by the thin-lens law. Property ``focal_length`` [mm]."""

        def __init__(self, props):
            mi.BSDF.__init__(self, props)
            self.focal_length = float(props.get("focal_length", 300.0))
            if not self.focal_length > 0:
                raise InputError(f"ideal_lens: focal_length must be > 0 [mm], got {self.focal_length}")
            flags = (mi.BSDFFlags.DeltaTransmission | mi.BSDFFlags.FrontSide
                     | mi.BSDFFlags.BackSide)
            self.m_flags = flags
            self.m_components = [flags]

        def sample(self, ctx, si, sample1, sample2, active=True):
            d = -si.to_world(si.wi)  # direction of travel, world
            az = dr.abs(d.z)
            ux = d.x / az - si.p.x / self.focal_length
            uy = d.y / az - si.p.y / self.focal_length
            out = dr.normalize(mi.Vector3f(ux, uy, dr.sign(d.z)))
            bs = dr.zeros(mi.BSDFSample3f)
            bs.wo = si.to_local(out)
            bs.pdf = mi.Float(1.0)
            bs.eta = mi.Float(1.0)
            bs.sampled_type = mi.UInt32(+mi.BSDFFlags.DeltaTransmission)
            bs.sampled_component = mi.UInt32(0)
            ok = active & (az > 0)
            return bs, dr.select(ok, mi.Spectrum(1.0), mi.Spectrum(0.0))

        def eval(self, ctx, si, wo, active=True):
            return mi.Spectrum(0.0)

        def pdf(self, ctx, si, wo, active=True):
            return mi.Float(0.0)

        def eval_pdf(self, ctx, si, wo, active=True):
            return mi.Spectrum(0.0), mi.Float(0.0)

        def to_string(self):
            return f"IdealLens[focal_length={self.focal_length} mm]"

    return register_bsdf(PLUGIN, IdealLens)
