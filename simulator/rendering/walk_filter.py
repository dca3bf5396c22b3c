"""The walk's light filtered over the image, within each class: fewer samples for the part of
the series that is smooth and costly.

The one-pass renderer renders the light the walk's vertices bring (mirror → mirror, and
with ``object_interreflection`` the object's own light) in a pass of its own
(``walk_rate``). That part is a few per cent of most caps' light (up to all of it where the
direct light cannot reach the camera: the brushed part's inner caps) but, through the
objects, most of the series' variance: the object's light is found by rare directions (a
wall, the mirror sending light back). It changes slowly over a class's pixels, so it is
averaged over a box of (2r + 1)² pixels, normalised over the pixels of the same label
(each scored class on its own; mixed and background pixels, label < 0, keep their
value): :func:`filtered_walk`.

Per pixel that is biased where the walk's light changes within r pixels: at the foot of a
wall, and with the within-class texture (albedo and roughness noise modulate the walk's
light as they do the direct light's; the box averages that modulation of the walk's part
away). A class's mean per cap moves only through the box's weighting at the class's
edges: measured against the same samples unfiltered (4 events, 48², r = 2), ≤ 0.6 % of a
cap's class mean on the default board and ≤ 0.7 % on the brushed part, whose inner caps
are all walk. Dividing by the direct light first (filtering W/D, "demodulated") kept the
texture but failed where D is small and noisy: −32 to −56 % on the brushed part's caps;
not kept. Neighbouring pixels of the result are correlated: a per-pixel noise measured on
it is its own (``tests/test_device_rung.py``, ``benchmarks/transport_ladder.py``).
"""
from __future__ import annotations

import numpy as np


def class_box(images, labels, radius: int) -> np.ndarray:
    """B of the module docstring: each (H, W) image of ``images`` (k, H, W) averaged over
    the (2r + 1)² box, normalised over the pixels of the same label ≥ 0; pixels of label
    < 0 keep their value. float64."""
    from scipy.ndimage import uniform_filter
    images = np.asarray(images, np.float64)
    out = images.copy()
    size = 2 * int(radius) + 1
    for lab in np.unique(labels[labels >= 0]):
        mask = (labels == lab).astype(np.float64)
        count = uniform_filter(mask, size, mode="constant")
        sel = mask > 0
        for j in range(images.shape[0]):
            s = uniform_filter(images[j] * mask, size, mode="constant")
            out[j][sel] = s[sel] / count[sel]
    return out


def filtered_walk(walk, labels, radius: int) -> np.ndarray:
    """The walk's (k, H, W) images [W/(sr·m²)] averaged within each class of ``labels``
    (H, W) over (2r + 1)² pixels (:func:`class_box`); float32."""
    if radius <= 0:
        return np.asarray(walk, np.float32)
    return class_box(walk, labels, radius).astype(np.float32)


__all__ = ["class_box", "filtered_walk"]
