"""Map (c): object size and displacement from F on the device rung, and the rung-error
table that ``render --rung auto`` reads."""
from __future__ import annotations

import math
import time

import numpy as np

from catadioptric.features import FDA
from catadioptric.features.evaluation import cross_validated_accuracy

from .config import StabilityConfig
from .rendered import crossing


def map_device(cfg_scene, sc: StabilityConfig, *, log=lambda *a: None) -> dict:
    """(c): per f and α, the device series against the distant one on disks of radius r at
    displacement d from F (the field is rendered once; a small object at d sees what the
    pixels at d see)."""
    from catadioptric.pipeline.renderers import Renderers
    from catadioptric.pipeline.series import DemoSettings
    from catadioptric.pipeline.setup import build_setup
    from catadioptric.simulator.optics.device import scaled_optics
    res = sc.device_resolution
    base = cfg_scene.replace(where="stability map c", camera={"resolution": res})
    s = DemoSettings.from_scene(cfg_scene, seed=sc.seed, fda_shrinkage=sc.fda_shrinkage)
    obj = build_setup(base, rung="distant").obj
    rows, table = [], {}

    def pair(setup):
        """Two renders (two seeds) of the series: their mean and its per-pixel noise."""
        a, b = (r.render_basis() for r in Renderers(setup, s).series_pair(2 * sc.device_spp))
        a, b = (x.reshape(x.shape[0], -1).T for x in (a, b))
        return 0.5 * (a + b), (a - b) / 2

    for f in sc.focal_lengths:
        g = base.section("device", where="stability map c", focal_length_mm=f)
        # the distant rung of the same f: the band, and so the basis, depends on f; the
        # lens scaled to the mirror (validate-geometry's ratios)
        lens = scaled_optics(base.optics, g)
        dcfg = base.replace(where="stability map c", device={"focal_length_mm": f},
                            optics={"lens_radius_mm": lens.lens_radius_mm,
                                    "lens_focal_length_mm": lens.lens_focal_length_mm})
        dist = build_setup(dcfg, rung="distant", obj=obj)
        A, A_noise = pair(dist)
        pts = dist.scene.pixel_points(1)[:, :, 0, :].reshape(-1, 2)
        for a in sc.alphas:
            cfg = dcfg.replace(where="stability map c", optics={"mirror_alpha": a})
            dev = build_setup(cfg, rung="device", obj=obj)
            t0 = time.perf_counter()
            B, B_noise = pair(dev)
            secs = (time.perf_counter() - t0) / 2
            lab = dev.labels.ravel()
            for d in sc.displacements_mm:
                for r in sc.radii_mm:
                    if d + r > 0.5 * base.camera.field_mm + 1e-9:
                        continue
                    sel = (np.hypot(pts[:, 0] - d, pts[:, 1]) <= r) & (lab >= 0)
                    y = lab[sel].astype(int)
                    if np.unique(y).size < 2 or np.bincount(y).min() < 4:
                        continue
                    Xd, Xv = A[sel], B[sel]
                    # the relative RMS difference, and the part of it that is not the render
                    # noise of the two means (removed in quadrature)
                    norm = np.mean(Xd ** 2)
                    raw = float(np.sqrt(np.mean((Xv - Xd) ** 2) / norm))
                    noise = float(np.sqrt((np.mean(A_noise[sel] ** 2)
                                           + np.mean(B_noise[sel] ** 2)) / norm))
                    err = float(np.sqrt(max(raw ** 2 - noise ** 2, 0.0)))
                    folds = max(2, min(5, int(np.bincount(y)[np.bincount(y) > 0].min())))
                    fda_d = FDA(shrinkage=s.fda_shrinkage).fit(Xd, y)
                    acc_transfer = cross_validated_accuracy(
                        Xv, y, lambda X, yy, w=fda_d.loadings_: (lambda Z: Z @ w),
                        n_splits=folds, seed=sc.seed)
                    acc_device = cross_validated_accuracy(
                        Xv, y, lambda X, yy: FDA(shrinkage=s.fda_shrinkage).fit(X, yy).transform,
                        n_splits=folds, seed=sc.seed)
                    acc_distant = cross_validated_accuracy(
                        Xd, y, lambda X, yy: FDA(shrinkage=s.fda_shrinkage).fit(X, yy).transform,
                        n_splits=folds, seed=sc.seed)
                    rows.append({"focal_length_mm": f, "alpha": a, "radius_mm": r,
                                 "displacement_mm": d, "pixels": int(sel.sum()),
                                 "series_relative_rms": round(err, 4),
                                 "series_relative_rms_raw": round(raw, 4),
                                 "render_noise": round(noise, 4),
                                 "accuracy_distant_patterns_on_device": round(acc_transfer, 4),
                                 "accuracy_device_patterns": round(acc_device, 4),
                                 "accuracy_distant_rung": round(acc_distant, 4),
                                 "se": round(math.sqrt(max(acc_device * (1 - acc_device), 1e-9)
                                                       / y.size), 4),
                                 "series_seconds": round(secs, 1)})
                    if d == 0:
                        table.setdefault(f"{f:g}", {}).setdefault(f"{a:g}", {})[f"{r:g}"] = err
            log(f"  (c) f {f:g} mm, α {a:g}: "
                + ", ".join(f"r {x['radius_mm']:g}/d {x['displacement_mm']:g}: err "
                            f"{x['series_relative_rms']:.3f}" for x in rows
                            if x["focal_length_mm"] == f and x["alpha"] == a))
    # boundary: at d = 0, the radius where distant-learned patterns lose > 1 point against
    # patterns learned on the device (default f and α where present)
    f0, a0 = base.device.focal_length_mm, base.optics.mirror_alpha
    near = [r for r in rows if r["displacement_mm"] == 0]
    pick = [r for r in near if r["focal_length_mm"] == f0 and r["alpha"] == a0] or near
    pick = sorted(pick, key=lambda r: r["radius_mm"])
    loss = [r["accuracy_device_patterns"] - r["accuracy_distant_patterns_on_device"] - 0.01
            for r in pick]
    cross = crossing([r["radius_mm"] for r in pick], loss, [r["se"] for r in pick],
                     log_x=False) if len(pick) > 1 else None
    first_bad = next((r["radius_mm"] for r, v in zip(pick, loss) if v > 0), None)
    return {"rows": rows, "rung_error_table": table, "resolution": res, "spp": sc.device_spp,
            "method": "fields rendered once per (f, α) (two seeds each), evaluated on disks of "
                      "radius r around (d, 0): a small object displaced by d sees what those "
                      "pixels see; series_relative_rms is the device-vs-distant difference "
                      "with the render noise of both removed in quadrature",
            "boundary": {"axis": "object radius [mm] at F", "method":
                         "FDA learned on the distant rung, applied through the device",
                         "value": cross["value"] if cross else first_bad,
                         "uncertainty": cross["range"] if cross else None,
                         "focal_length_mm": pick[0]["focal_length_mm"] if pick else None,
                         "alpha": pick[0]["alpha"] if pick else None,
                         "note": "the radius beyond which distant-learned patterns lose more "
                                 "than 1 point against patterns learned on the device itself"}}
