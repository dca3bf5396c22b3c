"""A Lambertian disk under one cap against the closed form (eq. 2 with R = ρ/π · cos θ).

Outgoing radiance L_o = ρ/π · ∫_cap cos θ dω = ρ · sin²(δ/2) · cos θ_c (cap above the horizon).

Tolerance: the envmap is a raster, so first the raster's own cosine integral (quadrature of
Mitsuba's ``eval`` on a fine grid) is checked against the closed form (discretisation
≤ 0.5 %); then the rendered mean over N pixels must match within 4 standard errors of the mean
(SEM = pixel std / √N; the disk is uniform so every pixel has the same expectation) plus that
discretisation bound.
"""
import math

import numpy as np
import pytest

from catadioptric.simulator.optics.geometry import DeviceGeometry
from catadioptric.simulator.optics.patterns import BasisPatterns, Pattern
from catadioptric.simulator.rendering.render import Renderer
from catadioptric.simulator.runtime import dr, mi
from catadioptric.simulator.rendering.scene import DistantScene

RHO = 0.5
DISC_TOL = 0.005


@pytest.fixture(scope="module")
def setup():
    basis = BasisPatterns.regular(DeviceGeometry())
    shapes = {"disk": {"type": "disk", "to_world": mi.ScalarTransform4f().scale(30.0),
                       "bsdf": {"type": "diffuse", "reflectance": RHO}}}
    scene = DistantScene(shapes, basis, resolution=24, field_mm=10.0, envmap_width=1024,
                         max_depth=2)
    return basis, scene


def _raster_cos_integral(scene, n=1500):
    t = (np.arange(n) + 0.5) / n * math.pi / 2
    p = (np.arange(4 * n) + 0.5) / (4 * n) * 2 * math.pi
    T, P = np.meshgrid(t, p, indexing="ij")
    st = np.sin(T)
    d = np.stack([st * np.cos(P), st * np.sin(P), np.cos(T)], -1).reshape(-1, 3)
    si = dr.zeros(mi.SurfaceInteraction3f, d.shape[0])
    si.wi = mi.Vector3f(-d.T.astype(np.float32))
    v = np.array(scene.scene.emitters()[0].eval(si)).reshape(T.shape)
    return float((v * np.cos(T) * st).sum() * (math.pi / 2 / n) * (2 * math.pi / (4 * n)))


@pytest.mark.parametrize("j", [0, 30, 59])
def test_lambertian_disk_under_one_cap(setup, j):
    basis, scene = setup
    w = np.zeros(basis.m)
    w[j] = 1.0
    pattern = Pattern(f"cap{j}", w)
    scene.set_pattern(pattern)
    a = 0.5 * basis.delta
    closed = math.pi * math.sin(a) ** 2 * math.cos(basis.theta[j])
    assert _raster_cos_integral(scene) == pytest.approx(closed, rel=DISC_TOL)

    img = Renderer(scene, spp=64, seed=3).render_one(pattern)
    expect = RHO / math.pi * closed
    sem = img.std(ddof=1) / math.sqrt(img.size)
    assert sem < 0.01 * expect  # the test has power: noise well under 1 %
    assert abs(img.mean() - expect) <= 4 * sem + DISC_TOL * expect
