"""``export-patterns``: a weights file's captures as projector images a real device shows.

The oracle is the way back: each PNG read from disk, its drive levels turned into emitted
radiance by the projector's γ, divided by the calibration and taken through Φ⁻¹ (least
squares on the raster's coverage of each cap) gives the weights the projector was asked to
show, within what quantising the drive to 2^bits − 1 levels allows: a drive step of 1/q
moves the emitted T = x^γ by at most γ·(½/q) (γ ≥ 1, x ≤ 1), and dividing by the
calibration c ≤ 1 by at most that over min c. Sixteen bits must then be ≈ 256× closer than
eight: the error is the quantisation's, not the geometry's. The manifest carries the
order, the ± sides and scales, and a capture model's exposures and frames."""
import json
import os

import numpy as np
import pytest

from clirun import run_cli
from catadioptric.simulator.files.images import read_png
from catadioptric.pipeline.pattern_files import parse_patterns
from catadioptric.pipeline.projector_images import emitted, projector_raster, weights_from_image
from catadioptric.pipeline.request import configure
from catadioptric.simulator.capture.camera import ProjectorModel

RES = 192


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    """A weights file over the default basis: a signed row (a ± pair), a non-negative row,
    and a capture model recording a 16-bit projector at γ 2.0."""
    cfg = configure(None)
    basis = cfg.basis.patterns(cfg.device)
    rng = np.random.default_rng(5)
    w = np.stack([rng.normal(size=basis.m), rng.uniform(0.1, 1.0, size=basis.m)])
    path = tmp_path_factory.mktemp("w") / "w.json"
    path.write_text(json.dumps({
        "weights": w.tolist(), "names": ["feature", "bright"], "basis": basis.to_dict(),
        "capture_model": {"projector": {"bits": 16, "gamma": 2.0},
                          "captures": [{"name": "feature+", "exposure_t_fw": 10.0,
                                        "frames": 2},
                                       {"name": "feature-", "exposure_t_fw": 10.0,
                                        "frames": 3},
                                       {"name": "bright", "exposure_t_fw": 20.0,
                                        "frames": 1}]}}))
    return str(path), cfg


def _export(tmp_path, spec, *extra):
    r = run_cli("export-patterns", "--patterns", spec, "--resolution", RES, "--out",
                tmp_path, "--quiet", *extra)
    assert r.returncode == 0, r.stderr
    with open(os.path.join(tmp_path, "manifest.json"), encoding="utf-8") as f:
        return json.load(f)


def test_the_manifest_follows_the_weights_and_their_capture_model(tmp_path, weights):
    spec, _ = weights
    m = _export(tmp_path, spec)
    assert [c["part"] for c in m["captures"]] == ["feature+", "feature-", "bright"]
    assert [c["side"] for c in m["captures"]] == ["+", "-", ""]
    assert [c["frames"] for c in m["captures"]] == [2, 3, 1]
    assert [c["exposure_t_fw"] for c in m["captures"]] == [10.0, 10.0, 20.0]
    assert all(c["scale"] > 0 for c in m["captures"])
    assert (m["projector"]["bits"], m["projector"]["gamma"], m["projector"]["resolution"]) \
        == (16, 2.0, RES)
    for c in m["captures"]:
        levels = read_png(os.path.join(tmp_path, c["file"]))
        assert levels.shape == (RES, RES) and levels.dtype == np.uint16
        assert levels.max() == c["max_level"] > 0
    # the flags override the recorded projector
    m8 = _export(tmp_path / "b", spec, "--bits", "8", "--gamma", "2.2")
    assert (m8["projector"]["bits"], m8["projector"]["gamma"]) == (8, 2.2)
    assert read_png(os.path.join(tmp_path / "b", m8["captures"][0]["file"])).dtype == np.uint8


def _round_trip(folder, weights, bits, gamma=2.2):
    """(largest weight error of the round trip, its worst-case bound) at ``bits``."""
    spec, cfg = weights
    m = _export(folder, spec, "--bits", str(bits), "--gamma", str(gamma))
    raster, cal = projector_raster(cfg, resolution=RES)
    patterns, _ = parse_patterns(spec, cfg.basis.patterns(cfg.device))
    q = 2 ** bits - 1
    errors = []
    for c, p in zip(m["captures"], patterns):
        levels = read_png(os.path.join(folder, c["file"]))
        T = emitted(levels, gamma=gamma, bits=bits)
        # the simulator's own projector model emits the same radiance for these patterns, up
        # to one drive level where T sits on a rounding boundary (it computes T in float32)
        want_T = ProjectorModel(gamma=gamma, bits=bits).emitted(raster.image(p) * cal)
        assert np.abs(T - want_T).max() <= gamma / q + 1e-7
        w = weights_from_image(T, raster, cal)
        errors.append(np.abs(w - p.weights).max())
    return max(errors), gamma * 0.5 / q / float(cal.min())


@pytest.mark.parametrize("bits", [8, 16])
def test_the_images_read_back_through_phi_inverse_give_the_weights(tmp_path, weights, bits):
    error, bound = _round_trip(tmp_path, weights, bits)
    assert error <= bound, (error, bound)


def test_sixteen_bits_quantise_finer_than_eight(tmp_path, weights):
    """The error scales with the drive's step (256× finer at 16 bits; measured ≈ 130×,
    asserted 50×): it is the quantisation's, not the geometry's."""
    e8, _ = _round_trip(tmp_path / "8", weights, 8)
    e16, _ = _round_trip(tmp_path / "16", weights, 16)
    assert e16 < e8 / 50, (e8, e16)
