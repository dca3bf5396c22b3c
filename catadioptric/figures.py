"""PNG figures for the demo (the paper's Figure 3), written atomically."""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from simulator.io import atomic_path  # noqa: E402
from simulator.patterns import PatternPair, ProjectorRaster  # noqa: E402


def _save(fig, path):
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
    plt.close(fig)


def pattern_rgb(pair: PatternPair, raster: ProjectorRaster) -> np.ndarray:
    """A ± pattern drawn through Φ (projector image): red positive, green negative."""
    rgb = np.zeros(raster.shape + (3,), np.float32)
    if pair.scale_pos > 0:
        rgb[..., 0] = raster.image(pair.positive)
    if pair.scale_neg > 0:
        rgb[..., 1] = raster.image(pair.negative)
    return np.clip(rgb[::-1], 0, 1)  # rows along +y: flip so +y is up on screen


def uniform_image(path, image, *, field_mm):
    fig, ax = plt.subplots(figsize=(4.5, 4.5))
    h = 0.5 * field_mm
    ax.imshow(image, cmap="gray", extent=(-h, h, -h, h), vmin=0,
              vmax=np.percentile(image, 99.5))
    ax.set(title="PCB under uniform illumination", xlabel="x [mm]", ylabel="y [mm]")
    _save(fig, path)


def score_images(path, scores, pairs, raster, *, field_mm, title="FDA"):
    n = len(scores)
    fig, axes = plt.subplots(1, n, figsize=(4.5 * n, 4.5), squeeze=False)
    h = 0.5 * field_mm
    for k, ax in enumerate(axes[0]):
        lo, hi = np.percentile(scores[k], [0.5, 99.5])
        ax.imshow(scores[k], cmap="gray", extent=(-h, h, -h, h), vmin=lo, vmax=hi)
        ax.set(title=f"{title} score {k + 1} (optical)", xlabel="x [mm]", ylabel="y [mm]")
        inset = ax.inset_axes([0.68, 0.68, 0.3, 0.3])
        inset.imshow(pattern_rgb(pairs[k], raster))
        inset.set_xticks([])
        inset.set_yticks([])
    _save(fig, path)


def joint_histogram(path, s1, s2, labels, names):
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.5))
    axes[0].hist2d(s1, s2, bins=128, norm=matplotlib.colors.LogNorm(), cmap="magma")
    axes[0].set(title="joint histogram of FDA scores", xlabel="score 1", ylabel="score 2")
    for k, name in enumerate(names):
        sel = labels == k
        axes[1].scatter(s1[sel][::5], s2[sel][::5], s=1, alpha=0.4, label=name)
    axes[1].legend(markerscale=8)
    axes[1].set(title="by ground-truth material", xlabel="score 1", ylabel="score 2")
    _save(fig, path)


def segmentation(path, pred_image, labels_image, names, *, field_mm):
    fig, axes = plt.subplots(1, 2, figsize=(9, 4.5))
    h = 0.5 * field_mm
    cmap = matplotlib.colors.ListedColormap(["#333333", "#2e7d32", "#c0c0c0", "#d4a017"])
    for ax, img, t in zip(axes, (pred_image, labels_image), ("k-means (FDA, 4 images)", "ground truth")):
        ax.imshow(img + 1, cmap=cmap, vmin=0, vmax=3, extent=(-h, h, -h, h),
                  interpolation="nearest")
        ax.set(title=t, xlabel="x [mm]")
    _save(fig, path)


def accuracy_chart(path, accuracy: dict):
    fig, ax = plt.subplots(figsize=(6, 4))
    for name, curve in accuracy.items():
        xs = sorted(int(k) for k in curve)
        ax.plot(xs, [curve[str(x)] for x in xs], "o-", label=name)
    ax.set(xlabel="captured images", ylabel="10-fold accuracy", title="accuracy vs images")
    ax.grid(alpha=0.3)
    ax.legend()
    _save(fig, path)
