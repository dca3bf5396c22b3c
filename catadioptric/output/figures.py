"""PNG figures (the paper's Figures 3 and 4), written atomically. Every function draws and
saves one figure and returns its file name."""
from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from catadioptric.simulator.files.io import atomic_path  # noqa: E402
from catadioptric.simulator.optics.patterns import PatternPair, ProjectorRaster  # noqa: E402

#: colours of classes in segmentations and scatter plots (mixed and background separately)
CLASS_COLOURS = ["#2e7d32", "#c0c0c0", "#d4a017", "#1f77b4", "#d62728", "#9467bd",
                 "#8c564b", "#e377c2", "#17becf", "#bcbd22"]
MIXED_COLOUR, BACKGROUND_COLOUR = "#555555", "#000000"
RADIANCE = "radiance [W/(sr·m²)], relative"


def save_figure(fig, path) -> str:
    """Write ``fig`` as a PNG at ``path`` atomically (a temporary file, then a rename, so an
    interrupted run leaves no half-written figure), close it, and return the file's name."""
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
    plt.close(fig)
    return os.path.basename(path)


def class_colour(k: int) -> str:
    return CLASS_COLOURS[k % len(CLASS_COLOURS)]


def pattern_rgb(pair: PatternPair, raster: ProjectorRaster) -> np.ndarray:
    """A ± pattern drawn through Φ (projector image): red L⁺, green L⁻."""
    rgb = np.zeros(raster.shape + (3,), np.float32)
    if pair.scale_pos > 0:
        rgb[..., 0] = raster.image(pair.positive)
    if pair.scale_neg > 0:
        rgb[..., 1] = raster.image(pair.negative)
    return np.clip(rgb[::-1], 0, 1)  # rows along +y: flip so +y is up on screen


PATTERN_KEY = [Patch(color="red", label="L⁺ (positive part)"),
               Patch(color="lime", label="L⁻ (negative part)")]


def uniform_image(path, image, *, field_mm, title="under uniform illumination"):
    fig, ax = plt.subplots(figsize=(5.2, 4.5))
    h = 0.5 * field_mm
    im = ax.imshow(image, cmap="gray", extent=(-h, h, -h, h), vmin=0,
                   vmax=max(float(np.percentile(image, 99.5)), 1e-12), origin="upper")
    fig.colorbar(im, ax=ax, label=RADIANCE)
    ax.set(title=title, xlabel="x [mm]", ylabel="y [mm]")
    return save_figure(fig, path)


def labelled_score(path, score, labels, classes, *, field_mm, title):
    """One score image with the unscored pixels (background, mixed) masked (grey), a colour
    bar in the score's units
    and a legend of each class's mean score (its colour on the bar's scale)."""
    fig, ax = plt.subplots(figsize=(5.6, 4.5))
    h = 0.5 * field_mm
    lab = None if labels is None else np.asarray(labels)
    shown = score if lab is None else np.ma.masked_where(lab < 0, score)
    vals = np.asarray(score)[lab >= 0] if lab is not None and np.any(lab >= 0) else score
    lo, hi = np.percentile(vals, [0.5, 99.5])
    cmap = plt.get_cmap("viridis").copy()
    cmap.set_bad("0.75")
    im = ax.imshow(shown, cmap=cmap, extent=(-h, h, -h, h), vmin=lo, vmax=max(hi, lo + 1e-12))
    fig.colorbar(im, ax=ax, label="score [W/(sr·m²)], relative")
    if lab is not None and classes:
        handles = []
        for k, name in enumerate(classes):
            sel = lab == k
            if np.any(sel):
                m = float(np.mean(score[sel]))
                handles.append(Patch(color=cmap(im.norm(m)), label=f"{name}: mean {m:.4g}"))
        handles.append(Patch(color="0.75", label="background, mixed (not scored)"))
        ax.legend(handles=handles, loc="lower right", fontsize=7, title="classes",
                  title_fontsize=7)
    ax.set(title=title, xlabel="x [mm]", ylabel="y [mm]")
    return save_figure(fig, path)


def score_images(path, scores, pairs, raster, *, field_mm, title="FDA"):
    n = len(scores)
    fig, axes = plt.subplots(1, n, figsize=(5.4 * n, 4.6), squeeze=False)
    h = 0.5 * field_mm
    for k, ax in enumerate(axes[0]):
        lo, hi = np.percentile(scores[k], [0.5, 99.5])
        im = ax.imshow(scores[k], cmap="gray", extent=(-h, h, -h, h), vmin=lo, vmax=hi)
        fig.colorbar(im, ax=ax, label="score s⁺g(L⁺) − s⁻g(L⁻) [W/(sr·m²)]")
        ax.set(title=f"{title} score {k + 1} (optical, {pairs[k].n_images} images)",
               xlabel="x [mm]", ylabel="y [mm]")
        inset = ax.inset_axes([0.68, 0.68, 0.3, 0.3])
        inset.imshow(pattern_rgb(pairs[k], raster))
        inset.set_xticks([])
        inset.set_yticks([])
    axes[0][-1].legend(handles=PATTERN_KEY, loc="lower right", fontsize=7,
                       title="inset: projector image", title_fontsize=7)
    return save_figure(fig, path)


def joint_histogram(path, s1, s2, labels, names):
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    # the range covers every class (0.2–99.8 % per class), so no cluster is cut at the edge
    lo1 = min(np.percentile(s1[labels == k], 0.2) for k in range(len(names)) if np.any(labels == k))
    hi1 = max(np.percentile(s1[labels == k], 99.8) for k in range(len(names)) if np.any(labels == k))
    lo2 = min(np.percentile(s2[labels == k], 0.2) for k in range(len(names)) if np.any(labels == k))
    hi2 = max(np.percentile(s2[labels == k], 99.8) for k in range(len(names)) if np.any(labels == k))
    pad1, pad2 = 0.05 * (hi1 - lo1), 0.05 * (hi2 - lo2)
    rng = [[lo1 - pad1, hi1 + pad1], [lo2 - pad2, hi2 + pad2]]
    _, _, _, im = axes[0].hist2d(s1, s2, bins=128, range=rng,
                                 norm=matplotlib.colors.LogNorm(), cmap="magma")
    fig.colorbar(im, ax=axes[0], label="pixels per bin")
    axes[0].set(title="joint histogram of the FDA scores (paper Fig. 3d)", xlabel="score 1",
                ylabel="score 2")
    for k, name in enumerate(names):
        sel = labels == k
        step = max(1, sel.sum() // 3000)
        axes[1].scatter(s1[sel][::step], s2[sel][::step], s=2, alpha=0.5, label=name,
                        color=class_colour(k))
    axes[1].set(xlim=rng[0], ylim=rng[1], title="by ground-truth class", xlabel="score 1",
                ylabel="score 2")
    axes[1].legend(markerscale=6)
    return save_figure(fig, path)


def segmentation(path, pred_image, labels_image, names, *, field_mm, title="k-means"):
    """Predicted and true classes; mixed pixels (straddling two classes: not scored) and
    background (no labelled surface) in their own colours."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.6))
    h = 0.5 * field_mm
    colours = [BACKGROUND_COLOUR, MIXED_COLOUR] + [class_colour(k) for k in range(len(names))]
    cmap = matplotlib.colors.ListedColormap(colours)
    for ax, img, t in zip(axes, (pred_image, labels_image), (title, "ground truth")):
        ax.imshow(img.astype(int) + 2, cmap=cmap, vmin=0, vmax=len(colours) - 1,
                  extent=(-h, h, -h, h), interpolation="nearest")
        ax.set(title=t, xlabel="x [mm]", ylabel="y [mm]")
    handles = [Patch(color=class_colour(k), label=n) for k, n in enumerate(names)]
    handles += [Patch(color=MIXED_COLOUR, label="mixed (not scored)")]
    if np.any(labels_image == -2):
        handles += [Patch(color=BACKGROUND_COLOUR, label="background (not scored)")]
    fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 6), fontsize=8)
    fig.subplots_adjust(bottom=0.18)
    return save_figure(fig, path)


def accuracy_chart(path, accuracy: dict, *, n: int | None = None, title="accuracy vs images",
                   ax=None):
    """Accuracy against captured images per method (paper Fig. 4b), with ± 1 SE bars when
    ``n`` (pixels) is given."""
    from catadioptric.output.results import se
    own = ax is None
    if own:
        fig, ax = plt.subplots(figsize=(6.5, 4.2))
    markers = {"uniform": "*", "basis_all": "s"}
    for i, (name, curve) in enumerate(accuracy.items()):
        xs = sorted(int(k) for k in curve)
        ys = [curve[str(x)] for x in xs]
        err = [se(v, n) for v in ys] if n else None
        ax.errorbar(xs, ys, yerr=err, fmt=(markers.get(name, "o") + ("-" if len(xs) > 1 else "")),
                    label=name, capsize=2, ms=10 if name in markers else 4,
                    zorder=3 if name == "uniform" else 2)
    ax.set(xlabel="captured images", ylabel="accuracy", title=title, xscale="log")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    if own:
        return save_figure(fig, path)
    return None


def cap_ratios(path, comparison: dict, *, title: str):
    """Captured / simulated per cap and class (± 1 SE) after the global gain, with the
    tolerance band; the caps that disagree ringed."""
    fig, ax = plt.subplots(figsize=(8, 4))
    tol = comparison["tolerance"]
    for k, (name, c) in enumerate(comparison["classes"].items()):
        r, e = np.asarray(c["ratio"]), np.asarray(c["se"])
        x = np.arange(r.size)
        ax.errorbar(x, r, yerr=e, fmt="o-", ms=3, lw=0.8, capsize=1.5, label=name,
                    color=class_colour(k))
        bad = c["disagreeing_caps"]
        ax.plot(x[bad], r[bad], "o", ms=9, mfc="none", mec="#d62728")
    ax.axhspan(1 - tol, 1 + tol, color="0.85", zorder=0, label=f"± {tol:.0%}")
    ax.axhline(1, color="0.4", lw=0.8)
    ax.set(xlabel="cap", ylabel="captured / (gain · simulated)",
           title=f"{title} (gain {comparison['gain']:.4g}; ringed: beyond max(tolerance, 3 SE))")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def demo_figures(out: str, setup, series, patterns, optical, predicted) -> dict:
    """The demo's PNG figures (paper Figure 3): the uniform image, the FDA score images with
    their patterns, their joint histogram and the labels ``predicted`` per pixel (
    :func:`catadioptric.pipeline.accuracy.fda_segmentation`); returns {name: file name}."""
    field = setup.cfg.camera.field_mm
    raster = ProjectorRaster(setup.basis, setup.geometry, resolution=128, supersample=4)
    n_fda = len(patterns.fda_pairs)
    fda_opt = optical[:n_fda]
    mask = setup.mask.reshape(setup.labels.shape)
    names = {}
    names["uniform"] = uniform_image(os.path.join(out, "uniform.png"), series.uniform,
                                     field_mm=field)
    names["fda_scores"] = score_images(os.path.join(out, "fda_scores.png"), fda_opt,
                                       patterns.fda_pairs, raster, field_mm=field)
    if n_fda >= 2:
        names["fda_joint_histogram"] = joint_histogram(
            os.path.join(out, "fda_joint_histogram.png"), fda_opt[0][mask], fda_opt[1][mask],
            setup.y, setup.classes)
    names["fda_segmentation"] = segmentation(
        os.path.join(out, "fda_segmentation.png"), predicted, setup.labels, setup.classes,
        field_mm=field, title=f"k-means on the FDA scores "
        f"({sum(p.n_images for p in patterns.fda_pairs)} images)")
    return names


def designed_patterns(path, designs: dict, basis, raster, *, title: str):
    """The designed capture patterns (``{k: m × k array}``), each on the hemisphere (polar:
    radius θ [deg], angle φ; L(ω) of eq. 14 over the caps) and as the projector image
    through Φ. One column per capture, two rows per design."""
    from catadioptric.simulator.optics.patterns import Pattern
    cols = max(P.shape[1] for P in designs.values())
    rows = 2 * len(designs)
    fig = plt.figure(figsize=(2.6 * cols, 2.6 * rows))
    th, ph = np.meshgrid(np.radians(np.linspace(0.0, 90.0, 91)),
                         np.radians(np.linspace(0.0, 360.0, 181)), indexing="ij")
    for r, (k, P) in enumerate(designs.items()):
        for j in range(P.shape[1]):
            w = np.clip(P[:, j], 0.0, 1.0)
            ax = fig.add_subplot(rows, cols, 2 * r * cols + j + 1, projection="polar")
            ax.pcolormesh(ph, np.degrees(th), basis.evaluate(w, th, ph), cmap="magma",
                          vmin=0.0, vmax=1.0, shading="auto")
            ax.set_yticks([30, 60, 90])
            ax.set_yticklabels([])
            ax.set_xticklabels([])
            ax.set_title(f"k = {k}: capture {j + 1}", fontsize=9)
            ax = fig.add_subplot(rows, cols, (2 * r + 1) * cols + j + 1)
            ax.imshow(raster.image(Pattern(f"d{k}_{j}", w))[::-1], cmap="magma", vmin=0.0,
                      vmax=1.0)
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title("through Φ (projector)", fontsize=8)
    fig.suptitle(title, fontsize=10)
    return save_figure(fig, path)
