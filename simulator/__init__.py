"""catadioptric.simulator: the catadioptric illumination device and its renderings.

Subpackages, in the order data flows: :mod:`.optics` (device parameters and the parabolic
projection Φ, patterns and the basis of caps, mirror, lens, projector, calibration) →
:mod:`.rendering` (the Mitsuba scenes, the integrator layer, the renderers) →
:mod:`.capture` (camera and projector models, photon budgets) and :mod:`.files` (EXR
series, resumable parts, Mitsuba XML). Shared by all: :mod:`.errors`, :mod:`.checks` (value
checks at the boundary) and :mod:`.runtime` (Mitsuba and Dr.Jit, imported lazily through it
and :mod:`._llvm`, so the geometry and pattern maths work without them). ``optics``,
``capture`` and ``files`` import no other subpackage; ``rendering`` imports ``optics``
(tests/test_layers.py).
"""
__version__ = "0.1.0"
