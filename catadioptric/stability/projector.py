"""Map (b): projector bit depth and gamma mismatch."""
from __future__ import annotations

import numpy as np

from .config import StabilityConfig
from .rendered import Rendered, holdout_accuracy


def projected_weights(w_part, scale, projector) -> np.ndarray:
    """What a projector model emits for a ± part: each cap's weight w/s in [0, 1] through
    the model, times s (the cap-level model: every projector pixel of a cap shows its
    weight)."""
    return scale * np.asarray(projector.emitted(np.asarray(w_part) / scale), dtype=np.float64)

def map_projector(rd: Rendered, sc: StabilityConfig, *, log=lambda *a: None) -> dict:
    """(b): optical-score error and accuracy against projector bits and gamma mismatch."""
    from catadioptric.simulator.capture.camera import ProjectorModel

    def scores(projector):
        out = []
        for pair in rd.pairs:
            w = np.zeros(rd.G.shape[1])
            if pair.scale_pos > 0:
                w += projected_weights(pair.positive.weights, 1.0, projector) * pair.scale_pos
            if pair.scale_neg > 0:
                w -= projected_weights(pair.negative.weights, 1.0, projector) * pair.scale_neg
            out.append(rd.G @ w)
        return np.stack(out, 1)

    ideal = scores(ProjectorModel())
    # the render noise of an optical score (two seeds) is what "beyond noise" means here
    noise = {}
    for k, pair in enumerate(rd.pairs):
        var = sum((pair.scale_pos if p.name.endswith("+") else pair.scale_neg) ** 2
                  * rd.parts_noise[p.name] ** 2 for p in pair.patterns)
        noise[pair.name] = float(np.sqrt(np.mean(var)) / ideal[:, k].std())
    n_fda = sum(1 for p in rd.pairs if p.name.startswith("fda_"))

    def row(projector, **key):
        s = scores(projector)
        err = {p.name: float(np.sqrt(np.mean((s[:, k] - ideal[:, k]) ** 2)) / ideal[:, k].std())
               for k, p in enumerate(rd.pairs)}
        acc = holdout_accuracy(s[:, :n_fda], rd.y, rd.train)
        return {**key, "score_error": err, "max_score_error": max(err.values()),
                "accuracy_fda": acc}

    bits_rows = [row(ProjectorModel(gamma=sc.gamma, bits=b), bits=b) for b in sc.bits]
    gamma_rows = [row(ProjectorModel(gamma=sc.gamma, bits=0, true_gamma=sc.gamma * (1 + g)),
                      gamma_mismatch=g) for g in sc.gamma_mismatch]
    acc_ideal = holdout_accuracy(ideal[:, :n_fda], rd.y, rd.train)
    floor = max(noise.values())
    bit_bound = next((r["bits"] for r in sorted(bits_rows, key=lambda r: r["bits"])
                      if r["max_score_error"] <= floor), None)
    ok_gamma = [abs(r["gamma_mismatch"]) for r in gamma_rows if r["max_score_error"] <= floor]
    worse_g = [abs(r["gamma_mismatch"]) for r in gamma_rows if r["max_score_error"] > floor]
    log(f"  (b) bits: errors {[round(r['max_score_error'], 4) for r in bits_rows]}; render "
        f"noise {floor:.4f}; gamma: {[round(r['max_score_error'], 4) for r in gamma_rows]}")
    return {"bits": bits_rows, "gamma": gamma_rows, "assumed_gamma": sc.gamma,
            "render_noise_relative": noise, "accuracy_ideal": acc_ideal,
            "model": "cap-level: every projector pixel of a cap shows the cap's weight through "
                     "the projector model (exact for a projector that draws caps with hard "
                     "pixel edges; anti-aliased cap edges are not modelled)",
            "boundary": {"axis": "projector bits (assumed γ = 2.2, linearised)",
                         "method": "optical FDA/PCA scores",
                         "value": bit_bound, "uncertainty": 1 if bit_bound else None,
                         "gamma_mismatch_within_noise": max(ok_gamma) if ok_gamma else 0.0,
                         "gamma_mismatch_beyond_noise": min(worse_g) if worse_g else None,
                         "render_noise_floor": floor,
                         "note": "the fewest bits whose score error stays within the render "
                                 "noise of the optical scores; gamma: the largest mismatch "
                                 "within it"}}
