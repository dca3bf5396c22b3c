"""``catadioptric`` command line (the application layer: the only one that sees both
``simulator`` and ``features``).

Errors: bad input of any kind (parameters, scene and series files, output paths, operating-
system errors around them) ends in one line on stderr naming what is wrong and exit status
2; an interrupt in one line saying which signal stopped the work and what is saved for a
rerun, exit status 130 (Ctrl-C, also when Dr.Jit wraps it) or 143 (SIGTERM); anything else
is a bug and shows its traceback with a request to report it.
"""
from __future__ import annotations

import argparse
import os
import sys

from catadioptric.simulator.errors import InputError

BUG_REPORT = ("catadioptric: this is a bug, not a problem with your input; please report it "
              "with the command line and the traceback above")


class _Formatter(argparse.HelpFormatter):
    """Help that shows every option's default (unless its text already says it)."""

    def _get_help_string(self, action):
        h = action.help or ""
        d = action.default
        if ("default" in h or d is None or d is False or d == argparse.SUPPRESS
                or not action.option_strings or action.required):
            return h
        return f"{h} (default: {action.default})" if h else f"default: {action.default}"


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (the usage is one ``--help`` away) and defaults shown."""

    def __init__(self, *args, **kw):
        kw.setdefault("formatter_class", _Formatter)
        # no abbreviations: `render --m 30` must not be read as `--method 30`
        kw.setdefault("allow_abbrev", False)
        super().__init__(*args, **kw)

    def error(self, message):
        print(f"{self.prog}: error: {message} (see {self.prog} --help)", file=sys.stderr)
        sys.exit(2)


def _int_at_least(lo, hi=None):
    """argparse type: an integer >= lo (and <= hi), with a message naming the bound."""
    def parse(s):
        try:
            v = int(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {s!r}")
        if v < lo or (hi is not None and v > hi):
            bound = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
            raise argparse.ArgumentTypeError(f"expected an integer {bound}, got {v}")
        return v
    return parse


def _finite(lo=None, open_lo=False, hi=None):
    """argparse type: a finite number >= lo (> lo with ``open_lo``) and <= hi."""
    def parse(s):
        import math
        try:
            v = float(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {s!r}")
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"expected a finite number, got {s!r}")
        if lo is not None and (v <= lo if open_lo else v < lo):
            raise argparse.ArgumentTypeError(f"expected a number {'>' if open_lo else '>='} "
                                             f"{lo}, got {v:g}")
        if hi is not None and v > hi:
            raise argparse.ArgumentTypeError(f"expected a number <= {hi:g}, got {v:g}")
        return v
    return parse


_positive_int = _int_at_least(1)
#: a sample count split into two renders of half each (the noise estimate needs both)
_pair_spp = _int_at_least(2)
_nonneg_int = _int_at_least(0)

SCENE_HELP = "TOML scene file (default: the built-in PCB and defaults, scenes/pcb.toml)"


def _scene(p):
    p.add_argument("--scene", default=None, help=SCENE_HELP)


def _quiet(p):
    p.add_argument("--quiet", action="store_true",
                   help="nothing on stderr but errors (no progress, no tables)")


def _capture_flags(p, *, what: str):
    """The camera and projector a capture model is made for (design, fit --budget)."""
    p.add_argument("--scene", default=None,
                   help="take the camera from this scene file's [camera] (full_well, "
                        "read_noise_e, bit_depth), where it has a full well; the flags below "
                        "override it")
    p.add_argument("--full-well", type=_finite(1), default=None,
                   help="camera full well [e⁻] (default: the scene's, else 1e4)")
    p.add_argument("--read-noise", type=_finite(0), default=None,
                   help="camera read noise [e⁻ RMS per frame] (default: the scene's, else 8)")
    p.add_argument("--adc-bits", type=_int_at_least(0), default=None,
                   help="camera ADC bits (0: none; default: the scene's bit_depth, else 12)")
    p.add_argument("--projector-bits", type=_int_at_least(0), default=None,
                   help="projector bits per pixel (0: ideal; default: the scene's "
                        "[projector], else 8); the patterns are " + what + " its levels")
    p.add_argument("--projector-gamma", type=_finite(0, open_lo=True), default=None,
                   help="the γ the projector is linearised for (default: the scene's "
                        "[projector] gamma with --scene, else 2.2)")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="catadioptric", description=__doc__.split("\n\n")[0].replace("``", ""))
    p.add_argument("--variant", choices=["llvm_ad_mono", "cuda_ad_mono"], default=None,
                   help="Mitsuba variant (default: cuda_ad_mono where a CUDA GPU is present, "
                        "else llvm_ad_mono)")
    sub = p.add_subparsers(dest="command", required=True)

    d = sub.add_parser("demo", help="the vertical slice: series, FDA/PCA patterns rendered "
                                    "optically, optical vs image-space, accuracy")
    _scene(d)
    d.add_argument("--out", default="out/demo", help="output folder (default out/demo)")
    d.add_argument("--rung", default=None, choices=["distant", "device", "auto"],
                   help="fidelity rung (default: the scene file's [render] rung, auto: the "
                        "device where the distant rung's measured error for the object's "
                        "size exceeds [render] rung_error, as for the built-in board); device: "
                        "projector + lens + mirror, and the gap to a distant-rung series")
    d.add_argument("--res", type=_positive_int, default=None, help="image size [px]")
    d.add_argument("--spp", type=_positive_int, default=None,
                   help="samples per pixel of the uniform image (default: the scene file's "
                        "[render] spp, 64)")
    d.add_argument("--series-spp", type=_pair_spp, default=None,
                   help="samples per pixel of the one-pass series (default: [render] "
                        "series_spp, 1024)")
    d.add_argument("--optical-spp", type=_pair_spp, default=None,
                   help="samples per pixel of the ± pattern renders, two seeds of half each "
                        "(default: [render] optical_spp, 256)")
    d.add_argument("--seed", type=_nonneg_int, default=1, help="render seed")
    d.add_argument("--m", type=_positive_int, default=None, help="number of basis patterns")
    d.add_argument("--delta", type=_finite(0, open_lo=True), default=None,
                   help="cap diameter δ [deg]")
    d.add_argument("--force", action="store_true",
                   help="run even above the size limits (catadioptric.pipeline.settings.LIMITS)")
    _quiet(d)

    rp = sub.add_parser("report", help="the paper's experiment in full + report.html "
                                       "(reuses the demo's series in --out)")
    _scene(rp)
    rp.add_argument("--out", default="out/demo", help="output folder (default out/demo)")
    rp.add_argument("--fs-max", type=_positive_int, default=50, help="forward-selection steps")
    rp.add_argument("--pca-max", type=_positive_int, default=25, help="PCA components")
    rp.add_argument("--nmf-max", type=_positive_int, default=10, help="NMF components")
    rp.add_argument("--stability", default=None,
                    help="a stability folder to include (default: out/stability if it exists)")
    rp.add_argument("--sweeps", default=None,
                    help="a folder of sweep folders to include (default: out/sweeps)")
    rp.add_argument("--compare", nargs="+", default=(),
                    help="folders of catadioptric compare to include (captures against the "
                         "simulation)")
    rp.add_argument("--rerun-demo", action="store_true",
                    help="with --scene: replace a demo in --out made with other settings "
                         "by one of the scene at its own (without it, such a demo is refused)")
    _quiet(rp)

    r = sub.add_parser("render", help="render an illumination series into one OpenEXR file")
    _scene(r)
    r.add_argument("--patterns", default="basis:60",
                   help="'basis:N', 'uniform', or a file of weights over the basis (k × m: "
                        ".npy, .json as written by 'fit', or text)")
    r.add_argument("--delta", type=_finite(0, open_lo=True), default=None,
                   help="cap diameter δ [deg]")
    r.add_argument("--rung", default=None,
                   choices=["distant", "local", "collimated", "device", "auto"],
                   help="distant: environment map; local: distant without shadow rays (basis "
                        "series only); device: projector + lens + mirror; collimated: "
                        "directionalarea beam + mirror; auto: the distant rung where its "
                        "measured error for the object's size is within --rung-error, else "
                        "the device (default: the scene file's [render] rung, auto)")
    r.add_argument("--rung-error", type=_finite(0, open_lo=True), default=None,
                   help="--rung auto: the largest relative RMS error of the distant series "
                        "against the device accepted (default: [render] rung_error, 0.05)")
    r.add_argument("--rung-table", default=None,
                   help="--rung auto: the error table of `catadioptric stability` (default: "
                        "the one shipped, catadioptric/pipeline/data/rung_errors.json)")
    r.add_argument("--method", default="auto",
                   choices=["auto", "one-pass", "per-pattern", "light-tracer"],
                   help="auto: one pass for a basis series, else per pattern (camera side on "
                        "the device rungs); light-tracer: ptracer through projector, lens and "
                        "mirror (spp × emitter_samples paths per pixel)")
    r.add_argument("--camera-side", action="store_true",
                   help="(the default on the device rungs; kept for old command lines)")
    r.add_argument("--res", type=_positive_int, default=None,
                   help="image size [px] (default: the scene file's [camera] resolution, 96)")
    r.add_argument("--spp", type=_positive_int, default=None,
                   help="samples per pixel (default: the scene file's [render] spp, 64)")
    r.add_argument("--seed", type=_nonneg_int, default=0, help="render seed")
    r.add_argument("--out", required=True, help="output .exr (written atomically)")
    r.add_argument("--rows-per-part", type=_positive_int, default=None,
                   help="one pass: rows per resumable part (default: ≈ 4 M camera samples); "
                        "the image does not depend on it")
    r.add_argument("--force", action="store_true",
                   help="render even above the size limits (see catadioptric.pipeline.settings.LIMITS)")
    _quiet(r)
    cam = r.add_argument_group("camera and projector models (override [camera]/[projector])")
    cam.add_argument("--exposure", type=_finite(0, open_lo=True),
                     help="gain radiance → signal (1 = full scale)")
    cam.add_argument("--full-well", type=_finite(0),
                     help="photo-electrons at full scale (shot noise)")
    cam.add_argument("--read-noise", type=_finite(0),
                     help="read noise [e⁻ RMS per frame] (needs a full well)")
    cam.add_argument("--bit-depth", type=int, help="ADC bits (0 = float)")
    cam.add_argument("--budget", type=_finite(0, open_lo=True),
                     help="a weights file with a capture model: total exposure [t_FW] split "
                          "over its captures, instead of the recorded one")
    cam.add_argument("--hdr", help="comma-separated exposures merged into one HDR image")
    cam.add_argument("--projector-gamma", type=_finite(0, open_lo=True),
                     help="native projector gamma")
    cam.add_argument("--projector-bits", type=int, help="projector quantisation (0 = none)")

    v = sub.add_parser("validate-geometry", help="check the device geometry by ray tracing")
    _scene(v)
    v.add_argument("--out", default="out/geometry", help="output folder")
    v.add_argument("--focal-length", type=_finite(0, open_lo=True), default=None,
                   help="mirror focal length f [mm] (default: the scene file's)")
    v.add_argument("--hole-radius", type=_finite(0), default=None,
                   help="hole radius [mm] (default: the scene file's)")
    v.add_argument("--rings", type=_positive_int, default=None, help="mirror tessellation rings")
    v.add_argument("--segments", type=_positive_int, default=None, help="mirror segments")
    v.add_argument("--rays", type=_positive_int, default=20000, help="rays traced")
    v.add_argument("--alpha", type=_finite(0, open_lo=True), default=None,
                   help="mirror GGX roughness α (default: the scene file's, 0.2)")
    v.add_argument("--quick", action="store_true",
                   help="fewer samples and chart points (for tests); the numbers are noisier")
    _quiet(v)

    e = sub.add_parser("export", help="write the scene as plain Mitsuba XML + PLY meshes")
    _scene(e)
    e.add_argument("--out", required=True, help="output folder")
    _quiet(e)

    i = sub.add_parser("info", help="print a series file's metadata and channels, or a "
                                    "scene's object, classes and basis")
    i.add_argument("file", nargs="?", default=None, help="a series .exr")
    _scene(i)
    i.add_argument("--res", type=_positive_int, default=None,
                   help="--scene: the image size [px] the pixel counts are for (default: "
                        "the scene file's [camera] resolution, 96)")
    i.add_argument("--caps", action="store_true", help="--scene: also the table of the caps")

    f = sub.add_parser("fit", help="fit FDA/PCA/NMF/forward selection on a basis series; "
                                   "write weights that 'render --patterns' takes")
    f.add_argument("--series", required=True, help="a basis series .exr (render --patterns "
                                                   "basis:N)")
    f.add_argument("--method", required=True, choices=["fda", "pca", "nmf", "fs"],
                   help="fda: Fisher discriminants (eq. 17); pca; nmf: non-negative "
                        "factors; fs: forward selection of basis images")
    f.add_argument("--components", type=_positive_int, default=None,
                   help="number of patterns (FDA: ≤ classes − 1, default all)")
    f.add_argument("--shrinkage", type=_finite(0), default=0.3, help="FDA shrinkage γ")
    f.add_argument("--class-weight", choices=["size", "balanced"], default="size",
                   help="FDA: classes weighed by their pixels (eq. 17) or equally (for small "
                        "classes such as defects)")
    f.add_argument("--seed", type=_nonneg_int, default=0,
                   help="seed of forward selection (its cross-validation folds), of the "
                        "recorded classifiers and of the captures they are fitted on")
    f.add_argument("--out", required=True, help="output .json")
    f.add_argument("--budget", type=_finite(0, open_lo=True), default=None,
                   help="record a capture model: the total exposure [t_FW] of the weights' "
                        "captures (each ± part one capture), for the camera and projector "
                        "below (default: none, ideal captures)")
    _capture_flags(f, what="shown as")
    _quiet(f)

    dg = sub.add_parser("design", help="design k projector patterns for a basis series' "
                                       "classes, the camera and a photon budget; write "
                                       "weights that 'render --patterns' takes")
    dg.add_argument("--series", nargs="+", metavar="SERIES",
                    help="labelled basis series .exr (render --patterns basis:N): one, or "
                         "several instances of the part (other boards, other parts from "
                         "production) rendered with the same basis")
    dg.add_argument("--train-instances", type=_positive_int, default=None,
                    help="instead of --series: design on instances 0 … N − 1 of the "
                         "--scene file's object (its variation seeds moved on: another part "
                         "from production; 0: the scene's own), rendered as basis series "
                         "and cached by hash")
    dg.add_argument("--holdout-instances", type=_nonneg_int, default=0,
                    help="with --scene: judge on K further instances (100 …) never seen")
    dg.add_argument("--res", type=_positive_int, default=None,
                    help="with --scene: the camera's resolution [px] (default: the scene's)")
    dg.add_argument("--instances-cache", default=None,
                    help="with --scene: where the instances' series are kept (default: "
                         "OUT.instances/ beside --out)")
    dg.add_argument("--captures", type=_positive_int, required=True,
                    help="captured images k (a ± pair counts two)")
    dg.add_argument("--out", required=True, help="output .json")
    dg.add_argument("--signed", action="store_true",
                    help="design ± pattern pairs (two captures each) instead of k "
                         "non-negative patterns")
    dg.add_argument("--class-weight", choices=["size", "balanced"], default="size",
                    help="classes weighed by their pixels or equally (small classes such "
                         "as defects)")
    dg.add_argument("--instances", choices=["pooled", "nuisance", "mean", "worst"],
                    default="nuisance",
                    help="with several series: how the criterion sees the instances — "
                         "their pixels pooled, pooled with the class means' shift between "
                         "instances weighed --instance-weight times (nuisance, the "
                         "default), the mean of the instances' criteria, or the worst")
    dg.add_argument("--instance-weight", type=_finite(0), default=10.0,
                    help="nuisance: the weight of the between-instance scatter (default 10; "
                         "1 is the pooled scatter)")
    dg.add_argument("--objective", choices=["fisher", "worst_pair", "balanced_logistic"],
                    default="fisher",
                    help="Fisher's criterion of all classes (default); its worst class pair "
                         "(no class — a rare defect — traded for the others); or the "
                         "directions of a class-balanced linear classifier of the basis "
                         "images, as ± pairs (--signed, 2(c − 1) captures at most)")
    dg.add_argument("--recall-floor", default=None, metavar="CLASS=F",
                    help="the recorded linear classifier finds at least this share F of "
                         "class CLASS's training pixels (its logit raised: a bound on the "
                         "miss rate, paid in false alarms); reported on the held-out "
                         "instances as linear_floor")
    dg.add_argument("--relative-error", type=_finite(0, hi=0.99), default=0.0,
                    help="an error of every capture that is not the camera's, relative to "
                         "its radiance (projector drift and flicker, the model's error): "
                         "designed for and evaluated with it (default 0)")
    dg.add_argument("--holdout", nargs="+", metavar="SERIES", default=None,
                    help="basis series of instances the design never sees: accuracy and "
                         "per-class recall on them, beside FDA, the noise-aware FDA and "
                         "uniform light")
    _capture_flags(dg, what="designed for")
    dg.add_argument("--budget", type=_finite(0, open_lo=True), default=60.0,
                    help="total exposure of the k captures [t_FW: the time in which the "
                         "reference pixel fills the well] (default 60, as stability: the "
                         "basis series' 60 frames)")
    dg.add_argument("--folds", type=_int_at_least(2), default=10,
                    help="cross-validation folds of the evaluation (default 10)")
    dg.add_argument("--no-evaluation", action="store_true",
                    help="write the patterns without comparing them with FDA")
    dg.add_argument("--check-optical", choices=["auto", "on", "off"], default="auto",
                    help="render the designed captures through the device (the series' "
                         "scene) and check them against G·p and the evaluation (auto: for "
                         "series of at most 64² px)")
    dg.add_argument("--seed", type=_nonneg_int, default=0, help="the design's random starts "
                                                               "and the evaluation's folds")
    _quiet(dg)

    s = sub.add_parser("score", help="a rendered weights file's feature images (EXR + PNG) "
                                     "and, with labels, its recorded classifier's accuracy")
    s.add_argument("--series", required=True, help="an .exr rendered with --patterns w.json")
    s.add_argument("--out", required=True, help="output folder")
    s.add_argument("--refit", action="store_true",
                   help="instead of the recorded classifier: k-means and a linear "
                        "classifier refitted on the feature images, cross-validated")
    _quiet(s)

    ins = sub.add_parser("inspect", help="apply a weights file's patterns and classifier to "
                                         "another instance: accuracy and recall by class, "
                                         "a segmentation")
    ins.add_argument("--weights", required=True, help="a weights file of design or fit")
    src = ins.add_mutually_exclusive_group(required=True)
    src.add_argument("--captures", default=None,
                     help="the instance's captures: render --patterns WEIGHTS of its scene")
    src.add_argument("--series", default=None,
                     help="the instance's basis series: its captures simulated with the "
                          "weights' capture model")
    ins.add_argument("--seed", type=_nonneg_int, default=0,
                     help="--series: the noise of the simulated captures (design's --seed "
                          "reproduces its own numbers)")
    ins.add_argument("--out", required=True, help="output folder")
    _quiet(ins)

    im = sub.add_parser("import", help="captured basis images (a real device's) and a label "
                                       "mask into a series file that fit, design, score "
                                       "and inspect read")
    im.add_argument("images", nargs="*",
                    help="the captures, one per basis cap in name order: a folder, files "
                         "or quoted globs (or --manifest)")
    im.add_argument("--manifest", default=None,
                    help="a CSV (file, cap, exposure, gain) or TOML ([[capture]] tables of "
                         "those keys) manifest, files relative to it, instead of IMAGES; "
                         "several rows of one cap are a bracket, merged")
    im.add_argument("--labels", required=True,
                    help="the label mask: an image of integer class values, as the captures")
    im.add_argument("--classes", required=True,
                    help="the mask's values and class names: 0=substrate,1=silver,2=gold")
    im.add_argument("--background", type=_nonneg_int, default=None,
                    help="a mask value that is not scored (default: none; every value must "
                         "then be a class)")
    _scene(im)
    im.add_argument("--m", type=_positive_int, default=None,
                    help="basis patterns the captures were taken under (default: the scene's)")
    im.add_argument("--delta", type=_finite(0, open_lo=True), default=None,
                    help="cap size δ [deg] (default: the scene's)")
    im.add_argument("--dark", default=None,
                    help="a dark frame (the projector dark, same exposure), subtracted")
    im.add_argument("--flat", default=None,
                    help="a flat field (a white reference), divided out at its mean")
    im.add_argument("--gamma", type=_finite(0.1, hi=10), default=1.0,
                    help="the camera's response: linear values are (v / full scale)^γ "
                         "(default: 1, a linear camera)")
    im.add_argument("--mask-saturated", action="store_true",
                    help="leave pixels at the full scale in any capture unscored (without "
                         "it they are refused)")
    im.add_argument("--out", required=True, help="output series (.exr)")
    _quiet(im)

    cm = sub.add_parser("compare", help="a captured series against the simulation of its "
                                        "scene: ratio per cap and class after one gain, "
                                        "residuals, where they disagree")
    cm.add_argument("--captured", required=True, help="the captured series (import)")
    cm.add_argument("--simulated", required=True, nargs="+",
                    help="the simulated series: render of the scene at the captures' size "
                         "and basis; two renders of independent seeds count its Monte "
                         "Carlo noise too")
    cm.add_argument("--tolerance", type=_finite(0, open_lo=True, hi=1), default=0.05,
                    help="the relative difference a cap may show beyond its noise "
                         "(default: 0.05)")
    cm.add_argument("--out", required=True, help="output folder")
    _quiet(cm)

    ca = sub.add_parser("calibrate", help="the device as built, fitted to captures of a "
                                          "calibration target: focal length, mirror "
                                          "roughness, offset, tilt, gain, projector γ")
    ca.add_argument("--captured", required=True,
                    help="the target's captured basis series (import)")
    _scene(ca)
    ca.add_argument("--fit", default="f,alpha,offset,tilt",
                    help="what to fit, some of f, alpha, offset, tilt (default: all; offset "
                         "and tilt need an [[object]] target)")
    ca.add_argument("--ramp", default=None,
                    help="a CSV of file, level (and exposure): captures of the uniform "
                         "pattern at requested levels in (0, 1], for the projector's γ")
    ca.add_argument("--dark", default=None, help="the ramp's dark frame, subtracted")
    ca.add_argument("--apply-to", default=None,
                    help="a scene file to write again with the fitted device "
                         "(DIR/<name>_calibrated.toml)")
    ca.add_argument("--spp", type=_positive_int, default=32,
                    help="camera samples per pixel of each render of the fit (default: 32)")
    ca.add_argument("--seed", type=_positive_int, default=1,
                    help="the fit's renders' seed, the same for each (default: 1)")
    ca.add_argument("--out", required=True, help="output folder")
    _quiet(ca)

    ex = sub.add_parser("export-patterns", help="a weights file's captures as the projector "
                                               "images a real device shows (PNG drive levels)"
                                               " and a manifest for the capture script")
    ex.add_argument("--patterns", required=True,
                    help="a weights file (design, fit, .npy, text), basis:N or uniform")
    _scene(ex)
    ex.add_argument("--resolution", type=_int_at_least(2, hi=8192), default=None,
                    help="the projector's native resolution, square [px] (default: the "
                         "scene's [device] projector_resolution)")
    ex.add_argument("--bits", type=int, choices=[8, 16], default=None,
                    help="bits per pixel of the PNGs (default: the weights file's projector "
                         "where it records 8 or 16, else 8)")
    ex.add_argument("--gamma", type=_finite(0.1, hi=10), default=None,
                    help="the γ the projector is linearised for (default: the weights "
                         "file's projector, else the scene's [projector] gamma)")
    ex.add_argument("--out", required=True, help="output folder")
    _quiet(ex)

    st = sub.add_parser("stability", help="where each method fails: stability maps a–g at a "
                                          "fixed photon budget")
    from catadioptric.stability.stability_cmd import add_arguments
    add_arguments(st)

    sw = sub.add_parser("sweep", help="a design-space sweep on Ray (grid, random or Bayesian "
                                      "search over scene-file keys)")
    sw.add_argument("--config", required=True, help="the sweep file (TOML)")
    sw.add_argument("--out", required=True, help="output folder (results.csv, points cache)")
    sw.add_argument("--address", default=None,
                    help="join a running Ray cluster: 'auto' or HOST:PORT (default: an "
                         "embedded local cluster with the machine's cores)")
    sw.add_argument("--workers", type=_positive_int, default=None,
                    help="local cluster: CPUs (default: all cores)")
    sw.add_argument("--serial", action="store_true", help="no Ray: every point in this process")
    _quiet(sw)

    mt = sub.add_parser("mitsuba", help="Mitsuba's own command line with the right libLLVM "
                                        "(e.g. to render an exported scene.xml)")
    mt.add_argument("mitsuba_args", nargs=argparse.REMAINDER)
    return p


def _interrupt(e: BaseException) -> bool:
    """Whether ``e`` is an interrupt, also as Dr.Jit wraps it (a RuntimeError whose cause,
    context or message is a KeyboardInterrupt)."""
    seen = set()
    while e is not None and id(e) not in seen:
        seen.add(id(e))
        if isinstance(e, KeyboardInterrupt):
            return True
        if isinstance(e, RuntimeError) and "KeyboardInterrupt" in str(e):
            return True
        e = e.__cause__ or e.__context__
    return False


def _report_interrupt(e: BaseException) -> int:
    """One line: which signal stopped the work and what is on disk for a rerun; the exit
    status 128 + the signal number (130 for Ctrl-C, 143 for SIGTERM)."""
    import signal

    from catadioptric.output.progress import Terminated, interrupt_signal, saved_for_resume
    sig = interrupt_signal() or (signal.SIGTERM if isinstance(e, Terminated) else signal.SIGINT)
    name = signal.Signals(sig).name
    saved = saved_for_resume()
    if saved:
        what = f"{saved}; run the same command again to resume"
    else:
        what = "no partial output was left (finished files are complete)"
    print(f"catadioptric: stopped by {name}: {what}", file=sys.stderr)
    return 128 + int(sig)


def _dispatch(args) -> int:
    if args.command == "demo":
        from catadioptric.demo.demo_cmd import cmd_demo
        return cmd_demo(args)
    elif args.command == "report":
        from catadioptric.demo.report_cmd import cmd_report
        return cmd_report(args)
    elif args.command == "render":
        from catadioptric.render.render_cmd import cmd_render
        return cmd_render(args)
    elif args.command == "validate-geometry":
        from catadioptric.device.geometry_cmd import cmd_validate_geometry
        return cmd_validate_geometry(args)
    elif args.command == "export":
        from catadioptric.render.render_cmd import cmd_export
        return cmd_export(args)
    elif args.command == "info":
        from catadioptric.render.render_cmd import cmd_info
        return cmd_info(args)
    elif args.command == "fit":
        from catadioptric.fit.fit_cmd import cmd_fit
        return cmd_fit(args)
    elif args.command == "design":
        from catadioptric.design.design_cmd import cmd_design
        return cmd_design(args)
    elif args.command == "score":
        from catadioptric.fit.score_cmd import cmd_score
        return cmd_score(args)
    elif args.command == "inspect":
        from catadioptric.design.inspect_cmd import cmd_inspect
        return cmd_inspect(args)
    elif args.command == "import":
        from catadioptric.device.import_cmd import cmd_import
        return cmd_import(args)
    elif args.command == "compare":
        from catadioptric.device.compare_cmd import cmd_compare
        return cmd_compare(args)
    elif args.command == "calibrate":
        from catadioptric.device.calibrate_cmd import cmd_calibrate
        return cmd_calibrate(args)
    elif args.command == "export-patterns":
        from catadioptric.device.export_cmd import cmd_export_patterns
        return cmd_export_patterns(args)
    elif args.command == "stability":
        from catadioptric.stability.stability_cmd import cmd_stability
        return cmd_stability(args)
    elif args.command == "sweep":
        from catadioptric.sweep.sweep_cmd import cmd_sweep
        return cmd_sweep(args)
    elif args.command == "mitsuba":
        from catadioptric.render.render_cmd import cmd_mitsuba
        return cmd_mitsuba(args)
    return 0


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.variant:
        os.environ["CATADIOPTRIC_VARIANT"] = args.variant  # read by catadioptric.simulator.runtime
    from catadioptric.output.progress import interruptible
    try:
        with interruptible():
            return _dispatch(args)
    except InputError as e:
        print(f"catadioptric: error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # `… | head`: the reader has gone; say nothing more
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # Python's flush at exit would fail again
        return 141  # 128 + SIGPIPE, as a shell reports a process a pipe stopped
    except OSError as e:  # the file system: permissions, full disk, missing folders …
        where = f" ({e.filename})" if getattr(e, "filename", None) else ""
        print(f"catadioptric: error: {e.strerror or e}{where}", file=sys.stderr)
        return 2
    except UnicodeDecodeError as e:
        print(f"catadioptric: error: a file is not text (UTF-8): {e.reason}", file=sys.stderr)
        return 2
    except BaseException as e:
        if _interrupt(e):
            return _report_interrupt(e)
        if isinstance(e, SystemExit):
            raise
        import traceback
        traceback.print_exc()
        print(BUG_REPORT, file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
