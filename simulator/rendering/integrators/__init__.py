"""The integrator layer: Mitsuba plugins that render the project's images from the camera
side, bitwise reproducible for a given seed and independent of the block size.

- :mod:`.base` — :class:`~.base.CameraPassIntegrator`: film, sensor sampler kind and
  sample count, box filter, blocks of rows, ordered per-pixel sums, output on the device;
- :mod:`.sampling` — sample streams keyed by the global sample index (Latin-hypercube
  stratified), and the shared helpers (chord sampling of caps, disks, the MIS weight);
- :mod:`.props` — plugin parameters and the basis of caps;
- :mod:`.reflectance_field` — ``reflectance_field``: the distant (and local) rung's basis
  images in one pass;
- :mod:`.device_field` — ``device_field`` (the device rung's basis images in one pass) and
  ``device_pattern`` (one projector image);
- :mod:`.deterministic` — ``deterministic``: Mitsuba's own integrators (``direct``) on the
  layer's samples.

Importing the package registers every plugin, e.g.
``mi.load_dict({"type": "reflectance_field", "m": 60, "delta_deg": 15.0})``.
"""
from .base import CameraPassIntegrator
from .deterministic import DeterministicIntegrator
from .device_field import DeviceFieldIntegrator, DevicePatternIntegrator
from .reflectance_field import ReflectanceFieldIntegrator

__all__ = ["CameraPassIntegrator", "DeterministicIntegrator", "DeviceFieldIntegrator",
           "DevicePatternIntegrator", "ReflectanceFieldIntegrator"]
