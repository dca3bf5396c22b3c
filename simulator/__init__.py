"""catadioptric.simulator: the catadioptric illumination device and its renderings.

Modules, in the order data flows: :mod:`.geometry` (device parameters, the parabolic
projection Φ), :mod:`.patterns` (hemispherical patterns L(ω), basis caps, ± split,
rasterisation), :mod:`.scene` (the Mitsuba scene wrapper), :mod:`.render` (images and
illumination series). Mitsuba itself is imported lazily through :mod:`.runtime`, so the
geometry and pattern maths work without it.
"""
__version__ = "0.1.0"
