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

from scenes.pcb import PCB, PCBParams
from simulator.geometry import DeviceGeometry
from simulator.patterns import BasisPatterns, basis_series
from simulator.reflectance_field import OnePassRenderer
from simulator.render import Renderer
from simulator.runtime import mi
from simulator.scene import DistantScene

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


def test_registered_and_deterministic():
    basis = BasisPatterns.regular(DeviceGeometry(), m=6, delta_deg=30)
    scene = DistantScene({"disk": {"type": "disk", "to_world": mi.ScalarTransform4f().scale(30)}},
                         basis, resolution=8, max_depth=2)
    integ = mi.load_dict({"type": "reflectance_field"})
    integ.set_basis(basis)
    assert integ.aov_names() == [f"basis_{j:03d}" for j in range(6)]
    t = np.array(mi.render(scene.scene, integrator=integ, spp=16, seed=3))
    assert t.shape == (8, 8, 6)
    again = np.array(mi.render(scene.scene, integrator=integ, spp=16, seed=3))
    assert np.array_equal(t, again)


def test_memory_is_bounded_by_blocks(monkeypatch):
    """Blocks of rows give the same image as one block (the block size only bounds memory)."""
    import simulator.reflectance_field as rf
    basis = BasisPatterns.regular(DeviceGeometry(), m=4, delta_deg=30)
    scene = DistantScene({"disk": {"type": "disk", "to_world": mi.ScalarTransform4f().scale(30),
                                   "bsdf": {"type": "diffuse"}}}, basis, resolution=16,
                         max_depth=2)
    whole = OnePassRenderer(scene, spp=16, seed=1).render_basis()
    monkeypatch.setattr(rf, "BLOCK_SAMPLES", 16 * 16 * 3)
    blocks = OnePassRenderer(scene, spp=16, seed=1).render_basis()
    # different blocks draw different random numbers: equal within noise, not bitwise
    assert abs(whole.mean() - blocks.mean()) < 0.02 * whole.mean()
