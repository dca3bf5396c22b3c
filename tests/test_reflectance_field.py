"""The one-pass renderer equals per-pattern rendering in expectation.

Both renderers run twice with independent seeds; half the mean squared difference of the two
runs estimates each one's per-pixel noise variance. If they agree in expectation,
RMS(one-pass₁ − per-pattern₁) ≈ √(σ²_one + σ²_per); the factor 1.25 allows ≈ 5 standard
errors of an RMS estimate over ~800 pixels (see test_optical.py). The per-pattern images use
the envmap raster (1024 wide) and Mitsuba's `direct` integrator; the one-pass uses exact caps,
so this also checks the raster against the caps it approximates.
"""
import numpy as np
import pytest

from catadioptric.scenes.pcb import PCB, PCBParams
from catadioptric.simulator.optics.geometry import DeviceGeometry
from catadioptric.simulator.optics.patterns import BasisPatterns, basis_series
from catadioptric.simulator.rendering.render import OnePassRenderer, Renderer
from catadioptric.simulator.runtime import mi
from catadioptric.simulator.rendering.scene import DistantScene

CAPS = [0, 5, 11]


@pytest.fixture(scope="module")
def renders():
    basis = BasisPatterns.regular(DeviceGeometry(), m=12, delta_deg=25)
    pcb = PCB(PCBParams(texture_res=128))
    scene = DistantScene(pcb.mitsuba_shapes(), basis, resolution=32, max_depth=2,
                         envmap_width=1024)
    mask = pcb.pixel_labels(scene.pixel_points(16)) >= 0
    one = [OnePassRenderer(scene, spp=256, seed=s).render_basis()[CAPS] for s in (1, 2)]
    series = [basis_series(basis)[j] for j in CAPS]
    per = [Renderer(scene, spp=16, seed=s, emitter_samples=16).render(series) for s in (1, 2)]
    return mask, one, per


@pytest.mark.parametrize("i", range(len(CAPS)))
def test_one_pass_equals_per_pattern(renders, i):
    mask, one, per = renders
    a1, a2, b1, b2 = (x[i][mask] for x in (one[0], one[1], per[0], per[1]))
    var_a = np.mean((a1 - a2) ** 2) / 2
    var_b = np.mean((b1 - b2) ** 2) / 2
    bound = 1.25 * np.sqrt(var_a + var_b)
    assert np.sqrt(np.mean((a1 - b1) ** 2)) <= bound
    assert a1.std() > 3 * bound  # the images carry signal well above the noise
    # pooled means agree within 4 standard errors
    se = np.sqrt((var_a + var_b) / a1.size)
    assert abs(a1.mean() - b1.mean()) <= 4 * se


def _disk_scene(basis, resolution, sampler="multijitter"):
    return DistantScene({"disk": {"type": "disk", "to_world": mi.ScalarTransform4f().scale(30),
                                  "bsdf": {"type": "roughplastic", "alpha": 0.2}}},
                        basis, resolution=resolution, max_depth=2, sampler=sampler)


def test_plugin_from_a_dictionary_and_deterministic():
    """``reflectance_field`` reads its basis from props (regular: m, δ, band), names one
    channel per cap, and gives the same bits for the same seed (and other bits for another)."""
    basis = BasisPatterns.regular(DeviceGeometry(), m=6, delta_deg=30)
    scene = _disk_scene(basis, 8)
    integ = mi.load_dict({"type": "reflectance_field", "m": 6, "delta_deg": 30.0,
                          "theta_min_deg": DeviceGeometry().theta_min_deg})
    assert integ.aov_names() == [f"basis_{j:03d}" for j in range(6)]
    np.testing.assert_allclose(integ.basis.theta, basis.theta, rtol=1e-12)
    t = np.array(integ.render(scene.scene, seed=3, spp=16))
    assert t.shape == (8, 8, 6) and t.min() > 0
    again = np.array(integ.render(scene.scene, seed=3, spp=16))
    assert np.array_equal(t, again)
    assert not np.array_equal(t, np.array(integ.render(scene.scene, seed=4, spp=16)))
    with pytest.raises(Exception, match="unknown parameter"):
        mi.load_dict({"type": "reflectance_field", "cap_sample": 2})
    with pytest.raises(Exception, match="cap_samples"):
        mi.load_dict({"type": "reflectance_field", "cap_samples": 0})


def _plain_scene(sampler, crop=None):
    film = {"type": "hdrfilm", "width": 16, "height": 16, "pixel_format": "luminance",
            "rfilter": {"type": "box"}}
    if crop:
        film.update(crop_offset_x=crop[0], crop_offset_y=crop[1], crop_width=crop[2],
                    crop_height=crop[3])
    return mi.load_dict({
        "type": "scene", "disk": {"type": "disk", "to_world": mi.ScalarTransform4f().scale(30),
                                  "bsdf": {"type": "roughplastic", "alpha": 0.2}},
        "sensor": {"type": "orthographic", "to_world": mi.ScalarTransform4f().look_at(
            origin=[0, 0, 100], target=[0, 0, 0], up=[0, 1, 0])
            @ mi.ScalarTransform4f().scale([9, 9, 1]), "sampler": {"type": sampler},
            "film": film}})


@pytest.mark.parametrize("sampler, spp", [("multijitter", 16), ("multijitter", 12),
                                          ("independent", 7)])
def test_block_size_and_crop_invariance(sampler, spp):
    """Samples are keyed by the global sample index: the image is bit for bit the same for
    any block size (here the whole image, 3 rows and 1 row per block), and a crop window
    takes the full image's samples (its pixels agree to float rounding: the sensor maps
    positions relative to the crop, so the rays differ in their last bits)."""
    kw = {"m": 4, "delta_deg": 30.0, "theta_min_deg": DeviceGeometry().theta_min_deg}
    scene = _plain_scene(sampler)
    whole = np.array(mi.load_dict({"type": "reflectance_field", **kw})
                     .render(scene, seed=1, spp=spp))
    assert whole.shape == (16, 16, 4) and whole.min() > 0
    for block in (16 * spp * 3, 1):
        part = np.array(mi.load_dict({"type": "reflectance_field", "block_samples": block, **kw})
                        .render(scene, seed=1, spp=spp))
        assert np.array_equal(whole, part), block
    crop = np.array(mi.load_dict({"type": "reflectance_field", **kw})
                    .render(_plain_scene(sampler, crop=(3, 5, 7, 6)), seed=1, spp=spp))
    np.testing.assert_allclose(crop, whole[5:11, 3:10], rtol=1e-4)


def test_filter_other_than_box_is_refused():
    basis = BasisPatterns.regular(DeviceGeometry(), m=4, delta_deg=30)
    scene = mi.load_dict({"type": "scene", "disk": {"type": "disk"},
                          "sensor": {"type": "orthographic", "film": {
                              "type": "hdrfilm", "width": 4, "height": 4,
                              "rfilter": {"type": "gaussian"}}}})
    with pytest.raises(ValueError, match="reconstruction filter"):
        mi.load_dict({"type": "reflectance_field", "m": 4}).render(scene, spp=1)
    del basis


@pytest.mark.parametrize("sampler, kw", [
    ("multijitter", {}),
    ("multijitter", {"bsdf_sampling": True, "cap_samples": 2, "cap_group": 7}),
    ("independent", {"bsdf_sampling": True, "block_samples": 300}),
    ("multijitter", {"shadow_rays": False, "cap_group": 4})])
def test_wide_caps_are_the_list_of_caps_bit_for_bit(sampler, kw):
    """``wide = true`` (each group of caps one kernel of a lane per camera sample and cap,
    traced once) against the list path (``wide = false``, the connection traced once
    per cap), an independent implementation of the same estimator: each lane draws the
    list path's numbers for its cap, so the PCB's images (its textures and several BSDFs,
    the glossy metals with MIS) are the same bits — for both samplers, several samples per
    cap, groups that do not divide m and blocks that end inside a pixel row."""
    from catadioptric.simulator.rendering.integrators.props import basis_props
    basis = BasisPatterns.regular(DeviceGeometry(), m=24, delta_deg=25)
    scene = DistantScene(PCB(PCBParams(texture_res=64)).mitsuba_shapes(), basis, resolution=12,
                         max_depth=2, sampler=sampler)
    img = {w: np.array(mi.render(scene.scene, integrator=mi.load_dict(
        {"type": "reflectance_field", **basis_props(basis), **kw, "wide": w}), spp=6, seed=2))
        for w in (False, True)}
    assert np.count_nonzero(img[True]) > img[True].size // 4
    np.testing.assert_array_equal(img[True], img[False])
