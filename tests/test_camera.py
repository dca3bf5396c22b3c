"""Camera and projector models: statistics that could fail if the model were wrong."""
import numpy as np
import pytest

from catadioptric.simulator.capture.camera import CameraModel, ProjectorModel

RNG = np.random.default_rng(0)


def test_ideal_camera_is_identity():
    x = RNG.random((8, 8))
    assert np.array_equal(CameraModel().capture(x, RNG), x.astype(np.float32))


def test_shot_and_read_noise_statistics():
    """Mean preserved; variance = L/(t·N_fw) + n·(σ_e/N_fw)²/t² in radiance units (Poisson
    + Gaussian read noise σ_e [e⁻] in each of n frames). With 10⁶ pixels the sample variance
    has a relative standard error of ≈ 0.14 %: a 3 % tolerance is > 20 standard errors and
    still catches a factor-of-exposure error, or read noise taken in full-scale units."""
    L, t, fw, rn = 0.2, 2.0, 1000.0, 10.0
    for frames in (1, 4):
        cam = CameraModel(exposure=t, full_well=fw, read_noise_e=rn, frames=frames)
        img = cam.capture(np.full((1000, 1000), L), np.random.default_rng(1)).astype(
            np.float64)
        assert img.mean() == pytest.approx(L, rel=2e-3)
        assert img.var() == pytest.approx(
            L / (t * fw) + frames * (rn / fw) ** 2 / t ** 2, rel=0.03)


def test_quantisation_and_saturation():
    cam = CameraModel(exposure=1.0, bit_depth=8)
    x = np.array([0.0, 0.5 / 255, 0.3, 1.0, 7.0])
    y = cam.capture(x, RNG)
    assert np.allclose(y * 255, np.round(y * 255), atol=1e-4)
    assert y[-1] == pytest.approx(1.0)  # saturates at full scale


def test_hdr_merge_extends_dynamic_range():
    x = np.geomspace(1e-3, 10.0, 2000)
    single = CameraModel(exposure=1.0, bit_depth=8).capture(x, RNG)
    hdr = CameraModel(exposure=1.0, bit_depth=8, hdr_exposures=(0.1, 1.0, 10.0, 100.0)).capture(x, RNG)
    rel = lambda y: np.abs(y - x) / x  # noqa: E731
    assert np.median(rel(hdr)) < 0.01
    assert rel(hdr).max() < 0.2
    assert rel(single)[x > 1.0].min() > 0.0 and rel(single).max() > 0.5  # single one saturates


def test_projector_linearisation_and_quantisation():
    L = np.linspace(0, 1, 1001)
    assert np.array_equal(ProjectorModel().emitted(L), L.astype(np.float32))
    p = ProjectorModel(gamma=2.2, bits=8)
    e = p.emitted(L)
    # linearised: error bounded by one drive step through the transfer, ≤ γ/255 · L^(1-1/γ)
    assert np.all(np.abs(e - L) <= 2.2 / 255 * np.maximum(L, 1 / 255) ** (1 - 1 / 2.2) + 1e-6)
    assert len(np.unique(e)) <= 256


@pytest.mark.parametrize("kw", [dict(exposure=0), dict(full_well=-1), dict(bit_depth=40),
                                dict(hdr_exposures=(1.0, -2.0)), dict(read_noise_e=3.0),
                                dict(full_well=1e3, frames=0)])
def test_bad_camera(kw):
    with pytest.raises(ValueError, match="camera"):
        CameraModel(**kw)
