"""Rendering: the Mitsuba scenes of the rung ladder (:mod:`.scene`), the integrator layer
(:mod:`.integrators`, Mitsuba plugins) and the renderers that make images and illumination
series from them (:mod:`.render`)."""
