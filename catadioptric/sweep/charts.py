"""The sweep's charts: Pareto fronts and one-parameter slices with ± 1 SE bars."""
from __future__ import annotations

import os

from .objectives import DIRECTIONS, pareto


SHORT = {"focal_length_mm": "f", "mirror_alpha": "α", "hole_radius_mm": "hole",
         "delta_deg": "δ", "rim_radius_mm": "rim"}


def _short(key: str) -> str:
    last = key.split(".")[-1]
    return SHORT.get(last, last)


def _pareto_chart(path, spec, ok, a, b, colour):
    """Objective b against a (colour: a third), ± 1 SE bars where measured, the Pareto
    front in red with its points labelled by their configuration."""
    from catadioptric.output.figures import save_figure, plt
    keys = list(spec["axes"])
    fig, ax = plt.subplots(figsize=(7, 5))
    pts = [(r[a], r[b]) for r in ok]
    front = pareto(pts, [DIRECTIONS.get(a, "minimize"), DIRECTIONS.get(b, "minimize")])
    ax.errorbar([p[0] for p in pts], [p[1] for p in pts],
                xerr=[r.get(a + "_se", 0) for r in ok], yerr=[r.get(b + "_se", 0) for r in ok],
                fmt="none", ecolor="0.7", lw=0.8, zorder=1)
    c = [r[colour] for r in ok] if colour else None
    sc = ax.scatter([p[0] for p in pts], [p[1] for p in pts], s=25, zorder=2,
                    **({"c": c, "cmap": "viridis"} if c is not None else {}))
    if c is not None:
        fig.colorbar(sc, ax=ax, label=colour)
    fr = sorted(front, key=lambda i: pts[i][0])
    # the front's points ringed and joined: a front of one point is drawn too
    ax.plot([pts[i][0] for i in fr], [pts[i][1] for i in fr], "r-", lw=1, marker="o", ms=9,
            mfc="none", zorder=3, label=f"Pareto front ({len(fr)} point{'s' * (len(fr) != 1)})")
    for n, i in enumerate(fr):
        ax.annotate(", ".join(f"{_short(k)}={ok[i]['point'][k]:g}" for k in keys), pts[i],
                    xytext=(4, 6 if n % 2 else -10), textcoords="offset points", fontsize=7)
    ax.set(xlabel=f"{a} ({DIRECTIONS.get(a, 'minimize')})",
           ylabel=f"{b} ({DIRECTIONS.get(b, 'minimize')})", title=spec["name"])
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return save_figure(fig, path)


def charts(out, spec, rows) -> list[str]:
    from catadioptric.output.figures import save_figure, plt
    ok = [r for r in rows if r["status"] == "ok"]
    files = []
    if not ok:
        return files
    objs = spec["objectives"]
    keys = list(spec["axes"])
    # one-parameter slices: each objective against each key (others as colours)
    fig, axes = plt.subplots(len(objs), len(keys), figsize=(4.2 * len(keys), 3.2 * len(objs)),
                             squeeze=False)
    for i, o in enumerate(objs):
        for j, k in enumerate(keys):
            ax = axes[i][j]
            others = [kk for kk in keys if kk != k]
            groups = {}
            for r in ok:
                groups.setdefault(tuple(r["point"].get(x) for x in others), []).append(r)
            xs_all = sorted({r["point"][k] for r in ok})
            span = (xs_all[-1] - xs_all[0]) or 1.0
            ng = len(groups)
            for n, (g, rs) in enumerate(sorted(groups.items(), key=lambda t: str(t[0]))):
                rs = sorted(rs, key=lambda r: r["point"][k])
                # groups side by side (a small offset along x) and in their own marker, so
                # that a line equal to another (an objective that ignores a key) stays seen
                dx = (n - (ng - 1) / 2) * 0.012 * span
                ax.errorbar([r["point"][k] + dx for r in rs], [r[o] for r in rs],
                            yerr=[r.get(o + "_se", 0) for r in rs], fmt="-",
                            marker="osD^v<>ph*"[n % 10], ms=3.5, capsize=2, alpha=0.85,
                            label=", ".join(f"{x.split('.')[-1]}={v}" for x, v in zip(others, g))
                            if others else None, color=f"C{n % 10}")
            ax.set(xlabel=k, ylabel=o)
            ax.grid(alpha=0.3)
            if others and i == 0:  # one legend per column: its colours mean its groups
                ax.legend(fontsize=6, title="lines: " + ", ".join(_short(x) for x in others),
                          title_fontsize=6)
    fig.tight_layout()
    files.append(save_figure(fig, os.path.join(out, "slices.png")))
    # Pareto fronts: the first two objectives (the third as colour), and time against
    # the first error or accuracy objective where the sweep measures time
    if len(objs) >= 2:
        files.append(_pareto_chart(os.path.join(out, "pareto.png"), spec, ok, objs[0],
                                   objs[1], objs[2] if len(objs) >= 3 else None))
    quality = [o for o in objs if o.startswith("accuracy") or "error" in o or "noise" in o]
    if "series_seconds" in objs and quality:
        files.append(_pareto_chart(os.path.join(out, "pareto_time.png"), spec, ok,
                                   "series_seconds", quality[0], None))
    return files
