"""Charts of the stability maps (one PNG per map; from :mod:`catadioptric.stability` results)."""
from __future__ import annotations

import os

from catadioptric.output.figures import save_figure, plt


def _boundary_line(ax, b, axis="x"):
    v = b.get("value")
    if isinstance(v, (int, float)):
        (ax.axvline if axis == "x" else ax.axhline)(v, color="r", ls="--", lw=1,
                                                    label=f"boundary {v:.3g}")
        unc = b.get("uncertainty")
        if isinstance(unc, list) and axis == "x":
            ax.axvspan(unc[0], unc[1], color="r", alpha=0.1)


def chart_a(path, r):
    fws = sorted({p["full_well"] for p in r["grid"]})
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.4))
    for i, fw in enumerate(fws):
        pts = [p for p in r["grid"] if p["full_well"] == fw]
        x = [max(p["read_noise"], 1e-2) for p in pts]
        for method, style in (("uniform", ":"), ("fda_optical", "-"), ("fda_digital", "--"),
                              ("pca_optical", "-."), ("design", "-")):
            if method not in pts[0]["accuracy"]:
                continue  # a run from before the designed row
            style = ("s" if method == "design" else "o") + style
            m = [p["accuracy"][method][0] for p in pts]
            e = [p["accuracy"][method][1] for p in pts]
            axes[0].errorbar(x, m, yerr=e, fmt=style, ms=3, color=f"C{i}",
                             label=f"{method}, FW {fw:g} e⁻", capsize=2)
        g = [p["fda_multiplexing_gain"][0] for p in pts]
        gp = [p["snr_predicted"]["fda_1"]["optical"] / p["snr_predicted"]["fda_1"]["digital"]
              for p in pts]
        axes[1].plot(x, g, "o-", color=f"C{i}", label=f"measured, FW {fw:g} e⁻")
        axes[1].plot(x, gp, "x--", color=f"C{i}", label=f"predicted, FW {fw:g} e⁻")
    axes[0].set(xscale="log", xlabel="read noise [e⁻ RMS]", ylabel="accuracy (held-out half)",
                title=f"(a) accuracy at a budget of {r['budget_t_fw']:g} full-well exposures")
    axes[0].legend(fontsize=6, ncol=2)
    axes[1].axhline(1, color="k", lw=1)
    axes[1].set(xscale="log", yscale="log", xlabel="read noise [e⁻ RMS]",
                ylabel="SNR optical / SNR image-space (fda_1)",
                title="multiplexing gain (Schechner et al. 2007)")
    axes[1].legend(fontsize=7)
    return save_figure(fig, path)


def chart_b(path, r):
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    floor = r["boundary"]["render_noise_floor"]
    bits = [x["bits"] for x in r["bits"]]
    axes[0].semilogy(bits, [x["max_score_error"] for x in r["bits"]], "o-",
                     label="max score error")
    axes[0].axhline(floor, color="k", ls=":", label="render noise of the optical scores")
    _boundary_line(axes[0], r["boundary"])
    ax2 = axes[0].twinx()
    ax2.plot(bits, [x["accuracy_fda"] for x in r["bits"]], "s--", color="C1", label="accuracy")
    ax2.set_ylabel("FDA accuracy")
    axes[0].set(xlabel="projector bits", ylabel="relative RMS score error",
                title=f"(b) quantisation (γ = {r['assumed_gamma']:g}, linearised)")
    axes[0].legend(fontsize=8, loc="upper right")
    g = [x["gamma_mismatch"] * 100 for x in r["gamma"]]
    axes[1].plot(g, [x["max_score_error"] for x in r["gamma"]], "o-", label="max score error")
    axes[1].axhline(floor, color="k", ls=":", label="render noise")
    axes[1].set(xlabel="true γ − assumed γ [%]", ylabel="relative RMS score error",
                title="linearisation error")
    axes[1].legend(fontsize=8)
    return save_figure(fig, path)


def chart_c(path, r):
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.4))
    rows = [x for x in r["rows"] if x["displacement_mm"] == 0]
    keys = sorted({(x["focal_length_mm"], x["alpha"]) for x in rows})
    for i, (f, a) in enumerate(keys):
        pts = sorted([x for x in rows if (x["focal_length_mm"], x["alpha"]) == (f, a)],
                     key=lambda x: x["radius_mm"])
        rr = [x["radius_mm"] for x in pts]
        axes[0].plot(rr, [x["series_relative_rms"] for x in pts], "o-", color=f"C{i}",
                     label=f"f {f:g} mm, α {a:g}")
        axes[1].plot(rr, [x["accuracy_distant_patterns_on_device"] for x in pts], "o-",
                     color=f"C{i}", label=f"distant-learned, f {f:g}, α {a:g}")
        axes[1].plot(rr, [x["accuracy_device_patterns"] for x in pts], "x--", color=f"C{i}")
    axes[0].set(xlabel="object radius at F [mm]", ylabel="relative RMS, device vs distant series",
                title="(c) the distant rung's error against the device")
    axes[0].legend(fontsize=7)
    _boundary_line(axes[1], r["boundary"])
    axes[1].set(xlabel="object radius at F [mm]",
                ylabel="FDA accuracy on the device (dashed: learned on it)",
                title="patterns learned on the distant rung, through the device")
    axes[1].legend(fontsize=6)
    return save_figure(fig, path)


def chart_d(path, r):
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    rows = r["train_per_class"]
    x = [row["train_per_class"] if row["train_per_class"] != "half" else
         2 * max(v["train_per_class"] for v in rows if v["train_per_class"] != "half")
         for row in rows]
    axes[0].errorbar(x, [row["accuracy"] for row in rows], yerr=[row["se"] for row in rows],
                     fmt="o-", label="accuracy")
    ax2 = axes[0].twinx()
    ax2.plot(x, [row["loading_angle_deg"] for row in rows], "s--", color="C1",
             label="loading angle between fits")
    ax2.set_ylabel("loading angle [deg]")
    axes[0].set(xscale="log", xlabel="training pixels per class (rightmost: half of all)",
                ylabel="FDA accuracy", title="(d) FDA against its training set (γ = 0.3)")
    g = [row for row in r["shrinkage"] if isinstance(row["shrinkage"], float)]
    axes[1].errorbar([max(row["shrinkage"], 1e-4) for row in g], [row["accuracy"] for row in g],
                     yerr=[row["se"] for row in g], fmt="o-", label="γ (ours)")
    lw = [row for row in r["shrinkage"] if not isinstance(row["shrinkage"], float)]
    for row in lw:
        axes[1].axhline(row["accuracy"], color="C2", ls="--", label=row["shrinkage"])
    axes[1].set(xscale="log", xlabel="shrinkage γ (0 drawn at 1e-4)", ylabel="FDA accuracy",
                title="shrinkage")
    axes[1].legend(fontsize=8)
    return save_figure(fig, path)


def chart_e(path, r):
    fig, ax = plt.subplots(figsize=(6, 5))
    for i, regime in enumerate(sorted({x["regime"] for x in r["rows"]})):
        pts = [x for x in r["rows"] if x["regime"] == regime]
        ax.errorbar([x["snr_predicted"] for x in pts], [x["snr_measured"] for x in pts],
                    yerr=[x["se"] for x in pts], fmt="o", color=f"C{i}", label=regime)
    lim = [min(x["snr_predicted"] for x in r["rows"]) * 0.8,
           max(x["snr_predicted"] for x in r["rows"]) * 1.2]
    ax.plot(lim, lim, "k-", lw=1)
    ax.set(xscale="log", yscale="log", xlabel="predicted score SNR (capture model)",
           ylabel="measured score SNR (20 draws)",
           title="(e) ± patterns: noise of s⁺L⁺ − s⁻L⁻")
    ax.legend()
    return save_figure(fig, path)


def chart_f(path, r):
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    rows = sorted(r["rows"], key=lambda x: x["coverage"])
    cov = [x["coverage"] for x in rows]
    for method in rows[0]["accuracy"]:
        axes[0].errorbar(cov, [x["accuracy"][method] for x in rows],
                         yerr=[x["se"] for x in rows], fmt="o-", label=method, capsize=2)
    _boundary_line(axes[0], r["boundary"])
    axes[0].set(xlabel="band coverage", ylabel="accuracy (5-fold CV)",
                title="(f) basis design: accuracy against coverage")
    axes[0].legend(fontsize=8)
    for name in r["smooth_patterns"]:
        axes[1].plot(cov, [x["truncation_error"][name] for x in rows], "o-", label=name)
    axes[1].set(xlabel="band coverage", ylabel="relative RMS truncation error",
                title="smooth patterns in the span of the caps")
    axes[1].legend(fontsize=8)
    return save_figure(fig, path)


def chart_g(path, r):
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    x = [row["n_init"] for row in r["restarts"]]
    axes[0].fill_between(x, [row["min"] for row in r["restarts"]],
                         [row["max"] for row in r["restarts"]], alpha=0.3, label="min–max")
    axes[0].plot(x, [row["median"] for row in r["restarts"]], "o-", label="median")
    axes[0].set(xscale="log", xlabel="k-means restarts (n_init)", ylabel="accuracy",
                title="(g) k-means seeds and restarts (FDA scores)")
    axes[0].legend()
    ratio = [row["ratio"] for row in r["imbalance"]]
    axes[1].errorbar(ratio, [row["minority_recall"] for row in r["imbalance"]],
                     yerr=[row["minority_recall_se"] for row in r["imbalance"]], fmt="o-",
                     label=f"recall of {r['minority_class']}")
    axes[1].plot(ratio, [row["accuracy"] for row in r["imbalance"]], "s--", label="accuracy")
    axes[1].axhline(0.5, color="k", ls=":")
    _boundary_line(axes[1], r["boundary"])
    axes[1].set(xscale="log", xlabel="class-size ratio (others : minority)",
                title="unequal class sizes")
    axes[1].legend(fontsize=8)
    return save_figure(fig, path)


CHARTS = {"a": chart_a, "b": chart_b, "c": chart_c, "d": chart_d, "e": chart_e, "f": chart_f,
          "g": chart_g}
NAMES = {"a": "camera_noise", "b": "projector", "c": "device", "d": "fda_conditioning",
         "e": "cancellation", "f": "basis_design", "g": "clustering"}


def write_charts(out: str, result: dict) -> dict:
    files = {}
    for letter, r in result["maps"].items():
        files[letter] = CHARTS[letter](os.path.join(out, f"map_{letter}_{NAMES[letter]}.png"), r)
    return files
