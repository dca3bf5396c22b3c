"""The device's optics: the paraboloid and the parabolic projection Φ (:mod:`.geometry`),
hemispherical patterns and the basis of caps (:mod:`.patterns`), the mirror, lens and
projector of the device rung (:mod:`.device`, :mod:`.lens`, :mod:`.fresnel_lens`) and the
per-direction calibration (:mod:`.calibration`)."""
