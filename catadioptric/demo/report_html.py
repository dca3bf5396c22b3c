"""The self-contained ``report.html`` (opens offline: figures, data and script inline):

the device and the scene (a paragraph each and a drawing of the device), the paper's claims
beside ours with standard errors and pass/fail, every accuracy point as tables and as the
paper's Fig. 4b with error bars (both objects), optical vs image-space per feature with its
noise-derived bound, the figures, live relighting of the basis series, the stability maps,
sweeps and comparisons of captures with the simulation when their results exist, timings
and provenance."""
from __future__ import annotations

import base64
import html
import json
import os
import time

import numpy as np

from catadioptric.output.results import recall_rows, se

PAPER = ("the paper “Optical feature extraction with illumination-encoded linear functions” "
         "(the method this tool simulates)")
CSS = """body{font-family:system-ui,sans-serif;max-width:1150px;margin:2em auto;padding:0 1em;
line-height:1.45;color:#222}img{max-width:100%}table{border-collapse:collapse;margin:.5em 0}
td,th{padding:3px 9px;border-bottom:1px solid #ddd;text-align:right;vertical-align:top}
td:first-child,th:first-child{text-align:left}th{background:#f3f3f3}.pass{color:#1a7f1a;
font-weight:600}.fail{color:#b00020;font-weight:600}code{font-size:90%}
.rl canvas{width:260px;height:260px;image-rendering:pixelated;border:1px solid #999;
margin:4px}.rl label{display:block;margin:2px 0}.note{color:#555;font-size:92%}
h2{border-bottom:2px solid #ccc;padding-bottom:2px;margin-top:1.6em}"""


def esc(x) -> str:
    return html.escape(str(x))


def fmt(v, digits=4):
    if isinstance(v, bool) or v is None:
        return esc(v)
    if isinstance(v, float):
        return f"{v:.{digits}g}" if abs(v) < 1e4 else f"{v:.3g}"
    return esc(v)


def img(path) -> str:
    with open(path, "rb") as f:
        return ("<img alt=\"" + esc(os.path.basename(path)) + "\" src=\"data:image/png;base64,"
                + base64.b64encode(f.read()).decode() + "\">")


def table(header, rows, cls="") -> str:
    h = "".join(f"<th>{esc(x)}</th>" for x in header)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table class=\"{cls}\"><tr>{h}</tr>{body}</table>"


def passfail(ok) -> str:
    return '<span class="pass">pass</span>' if ok else '<span class="fail">fail</span>'


# ---------------------------------------------------------------------------------------
# the relighting data
# ---------------------------------------------------------------------------------------
def relight_data(setup, series_images, patterns, *, raster_size=128) -> dict:
    """What the in-browser relighting needs: the basis images as float16 (image-major),
    the fitted patterns (normalised to max |w| = 1), and the caps' projector raster
    through Φ (cap index, 255 = none, and coverage 0–255 per pixel; caps do not overlap in
    the default basis — where they do, a pixel shows its largest cap)."""
    from catadioptric.simulator.optics.patterns import ProjectorRaster
    m, h, w = series_images.shape
    f16 = np.ascontiguousarray(series_images.astype(np.float16))
    raster = ProjectorRaster(setup.basis, setup.geometry, resolution=raster_size, supersample=4)
    cov = raster.matrix.toarray()  # (pixels, m)
    idx = np.where(cov.max(1) > 0, cov.argmax(1), 255).astype(np.uint8)
    val = np.round(255 * cov.max(1)).astype(np.uint8)
    pats = []
    for p in patterns:
        wts = np.asarray(p.weights, float)
        pats.append({"name": p.name, "weights": (wts / np.abs(wts).max()).tolist()})
    return {"width": w, "height": h, "m": m,
            "series_f16": base64.b64encode(f16.tobytes()).decode(),
            "raster_size": raster_size, "raster_cap": base64.b64encode(idx.tobytes()).decode(),
            "raster_cov": base64.b64encode(val.tobytes()).decode(), "patterns": pats,
            "bytes_series": int(f16.nbytes)}


def relight_section(data: dict) -> str:
    js_path = os.path.join(os.path.dirname(__file__), "assets", "relight.js")
    with open(js_path, encoding="utf-8") as f:
        js = f.read()
    mb = len(json.dumps(data)) / 1e6
    payload = json.dumps(data).replace("</", "<\\/")
    return f"""<h2 id="relight">Live relighting</h2>
<p>Light transport is linear: the image under a pattern L = Σ w<sub>j</sub>L<sub>j</sub> is
Σ w<sub>j</sub>g<sub>j</sub> (eq. 11), so this page recombines the rendered basis series
itself — no renderer at view time. Move the sliders (coefficients of the fitted FDA and PCA
patterns), or click caps on the projector image (each click: +1, −1, off) to paint a
pattern of your own. Shown: the projector image through Φ (red L⁺, green L⁻, as the
projector would show them), the images under L⁺ and L⁻ (one grey scale), and the score
s⁺g(L⁺) − s⁻g(L⁻) = G·w (auto-scaled). The series is embedded as float16
({data['bytes_series'] / 1e6:.2f} MB raw, {mb:.2f} MB in the page; recombination error
≤ 3·10⁻⁴ of the score's range).</p>
<div class="rl"><div id="rl-sliders"></div><button id="rl-reset">reset</button>
<div id="rl-readout" class="note"></div>
<div><canvas id="rl-projector" width="{data['raster_size']}" height="{data['raster_size']}"
title="projector image (click a cap)"></canvas>
<canvas id="rl-pos" width="{data['width']}" height="{data['height']}" title="g(L⁺)"></canvas>
<canvas id="rl-neg" width="{data['width']}" height="{data['height']}" title="g(L⁻)"></canvas>
<canvas id="rl-score" width="{data['width']}" height="{data['height']}" title="score"></canvas>
</div><p class="note">left to right: projector image · image under L⁺ · image under L⁻ ·
score image</p></div>
<script id="relight-data" type="application/json">{payload}</script>
<script>{js}</script>"""


# ---------------------------------------------------------------------------------------
# sections
# ---------------------------------------------------------------------------------------
def device_paragraph(r) -> str:
    d, sc = r["device"], r["scene"]
    return (f"<p>A projector sits at the focal point of a Fresnel lens, so its rays leave the "
            f"lens parallel to the optical axis; a paraboloid mirror z = f − r²/4f "
            f"(f = {fmt(d['focal_length_mm'])} mm, rim {fmt(d['rim_radius_mm'])} mm) with a "
            f"hole of radius {fmt(d['hole_radius_mm'])} mm reflects every such ray through "
            f"its focus F, where the object lies; a camera looks at it through the hole. A "
            f"direction ω = (θ, φ) is lit from the projector pixel at ρ = 2f·tan(θ/2) "
            f"(eq. 5), so a hemispherical pattern L(θ, φ) is projected as its parabolic "
            f"projection; the hole leaves θ ∈ [{d['theta_min_deg']:.2f}°, "
            f"{d['theta_max_deg']:.0f}°]. This report is on the <b>{esc(r['rung'])}</b> rung"
            + (" (the object lit by an environment map holding L(ω), eq. 2: the ideal "
               "device)" if r["rung"] == "distant" else
               f" (projector, lens and rough mirror, α = "
               f"{fmt(sc.get('optics', {}).get('mirror_alpha'))})")
            + ".</p>")


def scene_paragraph(r) -> str:
    o, px = r["object"], r["pixels"]
    b = r["basis"]
    kind = {"pcb": "the built-in synthetic PCB (solder mask, immersion-silver traces, ENIG "
                   "pads, noise-modulated albedo, roughness and micro-normals)",
            "gerber": "a board read from Gerber layers", "meshes": "meshes from the scene "
            "file with materials from the library"}.get(o.get("kind"), o.get("kind"))
    desc = esc((r.get("description") or "").strip())
    return (f"<p>The object is {kind}. Classes: "
            + ", ".join(f"<b>{esc(c)}</b> ({px['per_class'].get(c, 0)} px)" for c in r["classes"])
            + f"; {px['mixed']} mixed pixels (straddling two classes) and {px['background']} "
            f"background pixels are not scored. The camera sees "
            f"{r['scene']['resolution']}² px over {fmt(r['scene']['field_mm'])} mm. The basis: "
            f"m = {len(b['theta_deg'])} caps of δ = {b['delta_deg']:.4g}° on rings of equal "
            f"solid angle.</p>" + (f"<p class=\"note\">{desc}</p>" if desc else ""))


def claims_section(r) -> str:
    rows = []
    for c in r["claims"]:
        if c["claim"].startswith("FDA"):
            fda = c.get("fda") or {"images": 4, "accuracy": c.get("fda_4")}
            ours = (f"FDA {fda['images']} images {fmt(fda['accuracy'])}; best other: "
                    f"{esc(c['best_other']['method'])} ({c['best_other']['images']} images) "
                    f"{fmt(c['best_other']['accuracy'])}")
            if "margin" in c:
                ours += f"; margin {c['margin']:+.4f} (2 SE of the difference {c['two_se']:.4f})"
            if c.get("note"):
                ours += f"; {esc(c['note'])}"
        elif c["claim"].startswith("with at most"):
            ours = "; ".join(f"{esc(m)} {fmt(v['accuracy'])} ({v['images']})"
                             for m, v in c["at_most_2_images"].items()) + (
                f"; winner {esc(c['winner'])}")
        else:
            worst = max(c["optical_vs_digital"].values(), key=lambda v: v["relative_rms"] / v["bound"])
            ours = (f"every feature within its noise bound: {c['holds']}; closest: relative RMS "
                    f"{worst['relative_rms']:.4f} against {worst['bound']:.4f}")
        verdict = c.get("verdict", "holds" if c["holds"] else "does NOT hold")
        rows.append([esc(c["claim"]), esc(c["paper"]), ours,
                     '<span class="pass">within noise</span>' if verdict == "within noise"
                     else passfail(c["holds"])])
    return "<h2>The paper's claims, checked</h2>" + table(
        ["claim", "paper", "here (accuracy ± SE in the tables below)", ""], rows)


def recall_table(recall, counts) -> str:
    """Per-class recall of uniform light and FDA: what pixel accuracy hides when one class
    dominates (e.g. small defect classes)."""
    if not recall:
        return ""
    header, rows = recall_rows(recall, counts)
    return ("<h3>per-class recall (same cross-validation)</h3>"
            + table(header, [[esc(r[0]), *r[1:]] for r in rows])
            + "<p class=\"note\">The share of each class's pixels that k-means assigns to it; "
              "accuracy weighs classes by their pixels, recall does not.</p>")


def accuracy_tables(acc, n, title) -> str:
    rows = []
    for method, curve in acc.items():
        for k in sorted(curve, key=int):
            a = curve[k]
            rows.append([esc(method), k, f"{a:.4f}", f"{se(a, n):.4f}"])
    return f"<h3>{esc(title)}</h3>" + table(["method", "images captured", "accuracy", "SE"], rows)


def optical_section(r) -> str:
    rows = [[esc(k), f"{v['relative_rms']:.4f}", f"{v['bound']:.4f}",
             f"{v['noise_optical']:.4f}", f"{v['noise_digital']:.4f}", passfail(v["passed"])]
            for k, v in r["optical_vs_digital"].items()]
    des = r.get("optical_design")
    if des:
        rows += [[esc(f"{k} (designed capture)"), f"{v['relative_rms']:.4f}",
                  f"{v['bound']:.4f}", f"{v['noise_optical']:.4f}",
                  f"{v['noise_digital']:.4f}", passfail(v["passed"])]
                 for k, v in des["captures"].items()]
    html = ("<h2>Optical vs image-space scores</h2><p>Each feature's optical score "
            "s⁺g(L⁺) − s⁻g(L⁻), rendered twice with independent seeds, against G·w from the "
            "two halves of the series: the relative RMS difference (over the std of G·w) and "
            "the bound from the two renders of each side: the mean squared difference may "
            "exceed σ²<sub>optical</sub> + σ²<sub>image-space</sub> (per pixel, from the "
            "two renders) by at most 4 standard errors of its mean over the pixels. The "
            "designed captures (the budget study's 2-capture design) are compared the same "
            "way, each render and each half of the series captured with its own noise by the "
            "design's capture model.</p>" + table(
                ["feature", "relative RMS", "noise bound", "noise (optical)",
                 "noise (image space)", "within noise"], rows))
    if des:
        arows = [[esc(clf), f"{a['matched']['optical']['value']:.4f}",
                  f"{a['matched']['digital']['value']:.4f}",
                  f"{a['matched']['difference']:+.4f} ± {a['matched']['difference_se']:.4f}",
                  f"{a['matched']['p_value']:.3g}",
                  passfail(a["matched"]["agree"]), f"{a['optical']['value']:.4f}",
                  f"{a['evaluation']['value']:.4f} ± {a['evaluation']['se']:.4f}",
                  passfail(a["within_1_se"])]
                 for clf, a in des["accuracy"].items()]
        html += ("<p>The design's accuracy through the device: its recorded classifiers "
                 "(fitted on this object's pixels, no refitting) on the captured renders "
                 "and on G·p, both at the same Monte Carlo noise (each the truth plus one "
                 "draw of the renders' and the series' noise), their difference with its SE "
                 "on the same pixels and McNemar's exact test of it; and the renders alone "
                 "against the design's "
                 "cross-validated evaluation at the budget.</p>" + table(
                     ["classifier", "device (matched)", "G·p (matched)", "difference ± SE",
                      "McNemar p", "agree (p ≥ 0.05)", "device alone", "evaluation ± SE",
                      "within 1 SE"],
                     arows))
    return html


def budget_section(r) -> str:
    from catadioptric.output.results import BUDGET_HEADER, budget_rows
    st = r.get("budget_study")
    if not st:
        return ""
    cam = st["camera"]
    return ("<h2 id=\"budget\">Patterns designed at a photon budget</h2><p>Projector patterns "
            "designed for this object's classes, the camera and the number of captures "
            "(<code>catadioptric design</code>: a noise-aware Fisher criterion at a fixed "
            "total exposure) against uniform light, FDA and the noise-aware FDA at equal "
            f"captures: full well {cam['full_well_e']:g} e⁻, read noise "
            f"{cam['read_noise_e']:g} e⁻, 12-bit ADC, {cam['budget_t_fw']:g} t_FW in all"
            + (f", a {cam['projector_bits']}-bit projector (γ {cam['projector_gamma']:g})"
               if "projector_bits" in cam else "") + ". "
            f"{esc(st['protocol'])}.</p>"
            + table(BUDGET_HEADER, [[esc(c) for c in row]
                                    for row in budget_rows(st, r["classes"])]))


def stability_section(st, folder) -> str:
    if not st:
        return ""
    rows = [[esc(k), esc(b.get("axis")), esc(b.get("method")), fmt(b.get("value")),
             esc(json.dumps(b.get("uncertainty"))), esc(b.get("note", ""))]
            for k, b in st["boundaries"].items()]
    charts = "".join(img(os.path.join(folder, c)) for c in st.get("charts", {}).values()
                     if os.path.isfile(os.path.join(folder, c)))
    return ("<h2 id=\"limits\">Where it fails</h2><p>The stability maps "
            f"(<code>catadioptric stability</code>, {st['timings_s']['total']:.0f} s): each "
            "map's boundary — where a method stops beating uniform light, loses more than one "
            "point of its best accuracy, or where optical ≠ image-space beyond noise.</p>"
            + table(["map", "axis", "method", "boundary", "uncertainty", "meaning"], rows)
            + charts)


def sweeps_section(sweeps) -> str:
    if not sweeps:
        return ""
    parts = ["<h2>Design sweeps</h2>"]
    for folder, res in sweeps:
        sw = res["sweep"]
        keys = list(sw["axes"])
        rows = [[*(fmt(x["point"].get(k)) for k in keys),
                 *(fmt(x.get(o)) for o in sw["objectives"]), esc(x["status"])]
                for x in res["rows"]]
        parts.append(f"<h3>{esc(sw['name'])}</h3>" + table(keys + sw["objectives"] + ["status"],
                                                           rows))
        parts += [img(os.path.join(folder, c)) for c in res.get("charts", [])
                  if os.path.isfile(os.path.join(folder, c))]
    return "".join(parts)


def compare_section(comparisons) -> str:
    """Each ``catadioptric compare`` folder: the gain, per class the worst cap's ratio and the
    caps that disagree, and its chart."""
    if not comparisons:
        return ""
    parts = ["<h2 id=\"device\">The device against the simulation</h2><p>Captured series "
             "(<code>catadioptric import</code>) against the simulation of their scene "
             "(<code>catadioptric compare</code>): one global gain, then per cap and class "
             "captured / (gain · simulated) ± SE; a cap <em>disagrees</em> beyond "
             "max(tolerance, 3 SE).</p>"]
    for folder, c in comparisons:
        rows = [[esc(name), v["pixels"], f"{v['ratio'][v['worst_cap']]:.3f} ± "
                 f"{v['se'][v['worst_cap']]:.3f} (cap {v['worst_cap']})",
                 esc(", ".join(map(str, v["disagreeing_caps"])) or "none")
                 + ("" if v.get("judged", True) else " (too few pixels to judge)")]
                for name, v in c["classes"].items()]
        parts.append(f"<h3>{esc(os.path.basename(os.path.abspath(folder)))}</h3><p>gain "
                     f"{c['gain']:.4g}, tolerance {c['tolerance']:.0%}; SE from "
                     f"{esc(c.get('se_from', 'pixel spread'))}</p>"
                     + table(["class", "pixels", "worst cap (ratio ± SE)",
                              "caps that disagree"], rows))
        chart = os.path.join(folder, "cap_ratios.png")
        if os.path.isfile(chart):
            parts.append(img(chart))
    return "".join(parts)


def write_report(path, r, out, *, relight=None, stability=None, stability_dir=None,
                 sweeps=(), device_png=None, comparisons=()) -> None:
    from catadioptric.simulator.files.io import atomic_path
    figs = {**r.get("figures", {}), **r.get("report_figures", {})}
    captions = {
        "uniform": "The object under the uniform pattern (radiance, relative units).",
        "fda_scores": "FDA score images, optical (two ± captures each); inset: the pattern as "
                      "the projector shows it (red L⁺, green L⁻).",
        "fda_joint_histogram": "Joint histogram of the first two FDA scores (paper Fig. 3d), "
                               "and the same pixels coloured by class.",
        "fda_segmentation": "k-means on the optical FDA scores against the ground truth; mixed "
                            "and background pixels are not scored.",
        "accuracy": "Accuracy against the number of captured images, ± 1 SE (paper Fig. 4b): "
                    "cross-validated on the object, and a second object inspected with the "
                    "first one's patterns.",
        "patterns": "The fitted patterns as projector images through Φ.",
        "designed": "The patterns designed at the budget (catadioptric design): each "
                    "capture on the hemisphere (radius θ, angle φ) and through Φ."}
    fig_html = "".join(f"<figure>{img(os.path.join(out, v))}<figcaption class=\"note\">"
                       f"{esc(captions.get(k, k))}</figcaption></figure>"
                       for k, v in figs.items() if os.path.isfile(os.path.join(out, v)))
    n = r["pixels"]["scored"]
    cross = r.get("cross_object", {})
    timings = table(["stage", "seconds"], [[esc(k), f"{v:.1f}"] for k, v in r["timings_s"].items()])
    body = f"""<!doctype html><html lang="en"><head><meta charset="utf-8">
<title>catadioptric report — {esc(', '.join(r['classes']))}</title><style>{CSS}</style></head>
<body><h1>Optical feature extraction: {esc(r['object'].get('kind'))}, {esc(r['rung'])} rung</h1>
<p class="note">A simulation, in Mitsuba 3, of {PAPER}: learn a linear feature (FDA, PCA, …)
from an illumination series under point-like basis patterns, project it as a ± pattern pair,
and one subtraction of two captures gives the feature image.</p>
<h2>The device</h2>{device_paragraph(r)}{img(device_png) if device_png else ''}
<h2>The scene</h2>{scene_paragraph(r)}
{claims_section(r)}
<h2>Accuracy against the number of captured images</h2>
<p>{esc(r['accuracy_protocol'])}</p>
{accuracy_tables(r['accuracy'], n, 'one object, cross-validated')}
{recall_table(r.get('recall'), r['pixels']['per_class'])}
{accuracy_tables(cross.get('accuracy', {}), cross.get('pixels', 1),
                 'a second object, inspected with the first one’s patterns (optical)')
 if cross else ''}
<p class="note">{esc(cross.get('protocol', ''))}</p>
{optical_section(r)}
{budget_section(r)}
<h2>Figures</h2>{fig_html}
{relight_section(relight) if relight else ''}
{stability_section(stability, stability_dir)}
{sweeps_section(sweeps)}
{compare_section(comparisons)}
<h2>Timings</h2>{timings}
<h2>Provenance</h2><p class="note">Generated {time.strftime('%Y-%m-%d %H:%M:%S')} by
catadioptric {esc(r['versions']['catadioptric'])} (Mitsuba {esc(r['versions']['mitsuba'])},
Dr.Jit {esc(r['versions']['drjit'])}, {esc(r['versions']['variant'])}); settings
<code>{esc(json.dumps(r['settings']))}</code>; every number here is in
<code>summary.json</code>.</p></body></html>"""
    with atomic_path(path, suffix=".html") as tmp:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(body)
