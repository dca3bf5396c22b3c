"""The paraboloid mirror as a Mitsuba mesh reproduces Φ (eq. 5) for traced rays."""
import math

import numpy as np
import pytest

from catadioptric.simulator.optics.device import paraboloid_mesh, trace_phi
from catadioptric.simulator.optics.geometry import DeviceGeometry

GEOM = DeviceGeometry()


def test_phi_against_traced_rays():
    r = trace_phi(GEOM, n_rays=5000)
    assert r["hit_fraction"] == 1.0
    assert r["error_deg"].max() <= 0.05
    assert r["theta"].min() >= GEOM.theta_min and r["theta"].max() <= math.radians(89)
    assert r["miss_mm"].max() < 0.05  # the rays pass through F


def test_tessellation_error_converges_quadratically():
    coarse = trace_phi(GEOM, n_rays=3000, rings=40, segments=64)["error_deg"].max()
    fine = trace_phi(GEOM, n_rays=3000, rings=80, segments=128)["error_deg"].max()
    assert 2.5 < coarse / fine < 6  # ≈ 4 for second-order convergence


def test_mesh_geometry():
    m = paraboloid_mesh(GEOM, rings=20, segments=32)
    v = np.asarray(m.vertices)
    r = np.hypot(v[:, 0], v[:, 1])
    np.testing.assert_allclose(v[:, 2], GEOM.mirror_z(r), atol=1e-9)
    assert r.min() == pytest.approx(GEOM.hole_radius_mm) and r.max() == pytest.approx(GEOM.rim_radius_mm)
    n = np.asarray(m.vertex_normals)
    assert np.all(n[:, 2] < 0)  # normals face F (the reflecting side)
    # and so does the winding: Mitsuba's one-sided conductors need the geometric normal there
    assert np.all(np.asarray(m.face_normals)[:, 2] < 0)
    with pytest.raises(ValueError, match="rings"):
        paraboloid_mesh(GEOM, rings=1)


def test_validate_geometry_command(tmp_path):
    import json
    from clirun import run_cli
    r = run_cli("validate-geometry", "--out", tmp_path, "--rays", "2000", "--quick", "--quiet")
    assert r.returncode == 0, r.stderr
    g = json.loads((tmp_path / "geometry.json").read_text())
    assert g["passed"] and g["phi_max_error_deg"] <= 0.05
    assert g["calibrated_device_vs_distant_max"] <= 0.05
    assert len(g["calibrated_device_vs_distant"]) == 60
    assert g["theta_min_deg"] == pytest.approx(GEOM.theta_min_deg)
    fh = g["field_homogeneity"]["by_alpha"]
    assert fh["0.1"]["relative_at_object_edge"] < fh["0.2"]["relative_at_object_edge"]
    assert fh["0.1"]["efficiency"] > fh["0.2"]["efficiency"]  # homogeneity costs light
    assert g["crosstalk"]["by_alpha"]["0.2"]["extra"][-1] > 0  # light re-scattered by the mirror
    par = g["angular_error"]["parallax_by_focal_length_mm"]["50"]
    assert par["max_deg"][0] < 1e-3 and 8 < par["max_deg"][-1] < 15  # ≈ r/|RF| at 10 mm
    cal = json.loads((tmp_path / "calibration.json").read_text())
    assert cal["factor"][0] == pytest.approx(1.0) and cal["optics"]["mirror_alpha"] == 0.2
    for name in ("mirror.ply", "phi_error.png", "field.png", "angular_error.png",
                 "calibration.png"):
        assert (tmp_path / name).stat().st_size > 5000, name
    bad = run_cli("validate-geometry", "--out", tmp_path, "--hole-radius", "500")
    assert bad.returncode != 0 and "hole_radius_mm" in bad.stderr and "Traceback" not in bad.stderr
