"""The pieces of ``catadioptric calibrate`` against oracles of their own; the whole route
(captures of a device built other than assumed → the unknowns recovered) is walked in
tests/test_device_route.py, its tolerances measured in benchmarks/calibration.py."""
import math

import numpy as np
import pytest

from catadioptric.pipeline import calibration as cal
from catadioptric.simulator.errors import InputError


def test_gamma_from_a_ramp_is_the_exponent_of_its_power_law():
    """Means a·v^(γ_true/γ) with 0.2 % multiplicative noise at six levels: γ_true back within
    4 of its SE (the SE from the regression's residuals), the exponent as the closed form
    says; the ProjectorModel's own transfer (drive v^(1/γ), emitted drive^γ_true) is
    the oracle of the power law. One level, a level outside (0, 1] or a dark capture is
    refused."""
    from catadioptric.simulator.capture.camera import ProjectorModel
    levels = np.array([0.05, 0.1, 0.2, 0.4, 0.7, 1.0])
    proj = ProjectorModel(gamma=2.2, true_gamma=2.0)
    rng = np.random.default_rng(0)
    signals = 1234.0 * proj.emitted(levels).astype(np.float64) * (1 + 0.002 * rng.normal(
        size=levels.size))
    g = cal.fit_gamma(levels, signals, gamma=2.2)
    assert abs(g["true_gamma"] - 2.0) < 4 * g["se"] and g["se"] < 0.01
    assert g["exponent"] == pytest.approx(2.0 / 2.2, abs=4 * g["se"] / 2.2)
    for bad, match in (([0.5, 0.5], "two different levels"), ([0.5, 1.5], r"\(0, 1\]")):
        with pytest.raises(InputError, match=match):
            cal.fit_gamma(bad, [1.0, 2.0], gamma=2.2)
    with pytest.raises(InputError, match="dark frame"):
        cal.fit_gamma([0.5, 1.0], [0.0, 2.0], gamma=2.2)


def test_the_pose_is_the_rotations_and_shift_it_names():
    """pose_matrix against scipy's rotations: tilt about x, then about y, both through F,
    then the shift across the axis."""
    from scipy.spatial.transform import Rotation
    m = cal.pose_matrix(offset_x_mm=0.3, offset_y_mm=-0.2, tilt_x_deg=1.5, tilt_y_deg=-2.0)
    r = Rotation.from_euler("xy", [1.5, -2.0], degrees=True).as_matrix()  # extrinsic x, y
    np.testing.assert_allclose(m[:3, :3], r, atol=1e-12)
    np.testing.assert_allclose(m[:3, 3], [0.3, -0.2, 0.0], atol=1e-12)


def test_a_scene_written_back_loads_as_the_scene_it_came_from(tmp_path):
    """Every shipped scene file's tables, rebased and written elsewhere, load to the same
    configuration (sections and object) as the original file."""
    import glob
    import os

    from catadioptric.pipeline.scene_files import read_scene_tables, rebased, write_scene
    from catadioptric.pipeline.settings import load_scene_config
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    files = [os.path.join(root, "scenes", "pcb.toml"),
             os.path.join(root, "scenes", "calibration", "target.toml")] + sorted(
        glob.glob(os.path.join(root, "scenes", "suite", "*.toml")))
    for path in files:
        out = tmp_path / os.path.basename(path)
        write_scene(str(out), rebased(read_scene_tables(path), os.path.dirname(path)))
        a, b = load_scene_config(path).to_dict(), load_scene_config(str(out)).to_dict()
        for d in (a, b):
            d.pop("scene_file", None)
        assert a == b, path


def test_a_projector_with_a_gamma_mismatch_renders_in_one_pass_as_per_pattern():
    """The one-pass renderer folds a projector's γ mismatch (no quantisation) into the
    calibration, (c^(1/γ))^γ_true per cap pixel; the per-pattern renderer samples the
    projector's raster through the ProjectorModel itself. On a Lambertian probe, per cap
    (inner, middle, outer ring) they agree within 4 standard errors (two seeds each) plus
    the raster's anti-aliased edge: its partly covered pixels (7 % of a cap's here, at
    512² projector px) emit (v·c)^(γ_true/γ) of their coverage v, more than v·c^(γ_true/γ);
    measured +0.12–0.17 %, allowed 0.3 % (the ideal projector: 0.015 %). The mismatch
    itself (γ 2.0 shown for 2.2) brightens the outer cap by more than 1 % (c(θ) is lowest
    there: 0.7^(2.0/2.2 − 1) ≈ +3 % at the rim)."""
    from catadioptric.device.checks import probe_shapes
    from catadioptric.simulator.capture.camera import ProjectorModel
    from catadioptric.simulator.optics.geometry import DeviceGeometry
    from catadioptric.simulator.optics.patterns import BasisPatterns, basis_series
    from catadioptric.simulator.rendering.render import OnePassRenderer, Renderer
    from catadioptric.simulator.rendering.scene import DeviceScene
    geom = DeviceGeometry()
    basis = BasisPatterns.regular(geom, m=12, delta_deg=25)
    caps = [0, 5, 11]

    def scene(projector):
        return DeviceScene(probe_shapes(6.0), basis, geometry=geom, resolution=12,
                           field_mm=10.0, projector=projector)

    def one_pass(sc):
        return np.array([OnePassRenderer(sc, spp=128, seed=s).render_basis()[caps]
                         .mean((1, 2)) for s in (1, 2)], np.float64)
    mis = scene(ProjectorModel(gamma=2.2, true_gamma=2.0))
    one, flat = one_pass(mis), one_pass(scene(None))
    per = np.array([Renderer(mis, spp=64, seed=s, emitter_samples=4, method="camera_side")
                    .render([basis_series(basis)[j] for j in caps]).mean((1, 2))
                    for s in (1, 2)], np.float64)
    se = np.sqrt(((one[0] - one[1]) ** 2 + (per[0] - per[1]) ** 2) / 4)
    diff = per.mean(0) - one.mean(0)
    assert np.all(np.abs(diff) <= 4 * se + 0.003 * one.mean(0)), (diff / one.mean(0), se)
    assert one.mean(0)[-1] / flat.mean(0)[-1] > 1.01, (one, flat)


def test_fit_refuses_what_it_cannot_fit(tmp_path):
    """An offset or tilt of a built-in board, a series of another size, a name not in
    --fit: one error naming the cause."""
    from catadioptric.pipeline.request import configure
    cfg = configure(None)
    with pytest.raises(InputError, match=r"\[\[object\]\]"):
        cal.posed(cfg, cal.pose_matrix(offset_x_mm=0.1))
    with pytest.raises(InputError, match="--fit"):
        cal.parse_fit("f,zoom")
    assert cal.parse_fit("tilt,f") == ("focal_length_mm", "tilt_x_deg", "tilt_y_deg")
    with pytest.raises(InputError, match="renders"):
        cal.fit_device(np.ones((60, 8, 8)), cfg.replace(camera={"resolution": 16}),
                       unknowns=("focal_length_mm",), spp=2)
    assert math.isfinite(cal.nominal(cfg)["focal_length_mm"])
    with pytest.raises(InputError, match="true_mirror_alpha"):
        cal.Simulation(cfg.replace(optics={"true_mirror_alpha": 0.3}), spp=2)
