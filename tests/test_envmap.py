"""The envmap holds the pattern in our frame: Mitsuba's own eval at world directions."""
import math

import numpy as np
import pytest

from catadioptric.simulator.optics.geometry import DeviceGeometry, angle_between, central_angle, direction
from catadioptric.simulator.optics.patterns import BasisPatterns, Pattern, fibonacci_band
from catadioptric.simulator.runtime import dr, mi
from catadioptric.simulator.rendering.scene import DistantScene

GEOM = DeviceGeometry()
BASIS = BasisPatterns.regular(GEOM)


def _eval(scene, dirs):
    emitter = scene.scene.emitters()[0]
    si = dr.zeros(mi.SurfaceInteraction3f, dirs.shape[0])
    si.wi = mi.Vector3f(-dirs.T.astype(np.float32))  # wi points away from the emitter direction
    return np.array(emitter.eval(si)).ravel()


@pytest.fixture(scope="module")
def scene():
    return DistantScene({"disk": {"type": "disk"}}, BASIS, resolution=8, envmap_width=512)


@pytest.mark.parametrize("j", [0, 4, 13, 30, 59])
def test_cap_where_it_should_be(scene, j):
    w = np.zeros(BASIS.m)
    w[j] = 1.0
    scene.set_pattern(Pattern(f"cap{j}", w))
    th, ph = fibonacci_band(20000, 0.0, math.pi)
    d = central_angle(th, ph, BASIS.theta[j], BASIS.phi[j])
    v = _eval(scene, direction(th, ph))
    texel = 2 * math.pi / 512
    inside = d < BASIS.delta / 2 - 2 * texel
    outside = d > BASIS.delta / 2 + 2 * texel
    assert inside.sum() > 50
    np.testing.assert_allclose(v[inside], 1.0, atol=1e-5)
    np.testing.assert_allclose(v[outside], 0.0, atol=1e-6)


def test_phi_zero_is_plus_x(scene):
    """Cap 0 sits at φ = 0: Mitsuba must show it toward world +x (not −x, ±y)."""
    assert BASIS.phi[0] == 0.0
    w = np.zeros(BASIS.m)
    w[0] = 1.0
    scene.set_pattern(Pattern("phi0", w))
    s, c = math.sin(BASIS.theta[0]), math.cos(BASIS.theta[0])
    dirs = np.array([[s, 0, c], [-s, 0, c], [0, s, c], [0, -s, c], [0, 0, 1.0]])
    np.testing.assert_allclose(_eval(scene, dirs), [1, 0, 0, 0, 0], atol=1e-5)


def test_traverse_update_equals_fresh_load():
    w = np.zeros(BASIS.m)
    w[[3, 17, 44]] = [1.0, 0.5, 0.25]
    p = Pattern("mix", w)
    a = DistantScene({"disk": {"type": "disk"}}, BASIS, resolution=8, envmap_width=128)
    a.set_pattern(p)
    b = DistantScene({"disk": {"type": "disk"}}, BASIS, resolution=8, envmap_width=128)
    b.params["emitter.data"] = mi.TensorXf(b._envmap_data(p))
    b.params.update()
    th, ph = fibonacci_band(5000, 0.0, math.pi / 2)
    np.testing.assert_allclose(_eval(a, direction(th, ph)), _eval(b, direction(th, ph)), atol=1e-6)
    # and both sample the new pattern: emitter samples land in the lit caps
    em = a.scene.emitters()[0]
    it = dr.zeros(mi.Interaction3f, 4096)
    rng = np.random.default_rng(0)
    ds, _ = em.sample_direction(it, mi.Point2f(rng.random((2, 4096)).astype(np.float32)))
    d = np.array(ds.d, np.float64).T  # float32 directions, angles in float64 (atan2 form)
    dist = np.min([angle_between(d, direction(BASIS.theta[j], BASIS.phi[j]))
                   for j in (3, 17, 44)], 0)
    texel = 2 * math.pi / 128  # bilinear interpolation reaches one texel past the cap edge
    assert np.all(dist <= BASIS.delta / 2 + 1.5 * texel)


def test_zero_pattern_rejected(scene):
    with pytest.raises(ValueError, match="zero"):
        scene.set_pattern(Pattern("zero", np.zeros(BASIS.m)))
