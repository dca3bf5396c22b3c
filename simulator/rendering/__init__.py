"""Rendering: the Mitsuba scenes of the rung ladder (:mod:`.scene`), the integrator layer
(:mod:`.integrators`, Mitsuba plugins) and the renderers that make images and illumination
series from them (:mod:`.render`); the walk's filter within each class
(:mod:`.walk_filter`) and the adjoint of normal-mapped BSDFs for the light tracer
(:mod:`.adjoint_bsdf`)."""
