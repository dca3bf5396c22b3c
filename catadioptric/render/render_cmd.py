"""``catadioptric render``, ``info``, ``export`` and ``mitsuba``: illumination series as
OpenEXR files, and the scene as plain Mitsuba (PLY + XML).

Every input is checked before anything renders: the scene file, the patterns, the camera
model (applied after rendering), the output path, and the size of the request
(:func:`catadioptric.pipeline.request.check_request`)."""
from __future__ import annotations

import dataclasses
import json
import math
import os
import sys

import numpy as np

from catadioptric.simulator.errors import InputError

from catadioptric.pipeline.request import check_request, scene_config
from catadioptric.pipeline.rung import resolve_rung
from catadioptric.output.results import versions
from catadioptric.output.paths import check_output_dir, check_output_file
from catadioptric.pipeline.pattern_files import parse_patterns
from catadioptric.output.progress import Progress, resumable


def choose_method(args, setup, patterns) -> str:
    """``one-pass`` for a basis series wherever it applies, else ``per-pattern``
    (``light-tracer`` on the device rungs on request)."""
    method = getattr(args, "method", "auto") or "auto"
    light = setup.scene.light
    is_basis = all(p.name == f"basis_{j:03d}" for j, p in enumerate(patterns)) and len(
        patterns) == setup.basis.m
    if method == "light-tracer":
        if setup.rung not in ("device", "collimated"):
            raise InputError("--method light-tracer applies to the device and collimated rungs")
        return method
    problem = getattr(light, "camera_side_problem", lambda: None)()
    if problem and setup.rung in ("device", "collimated"):
        if method != "auto" or getattr(args, "camera_side", False):
            raise InputError(f"{'--camera-side' if args.camera_side else '--method ' + method}"
                             f": {problem}")
        return "light-tracer"
    if method == "one-pass" and not is_basis:
        raise InputError("--method one-pass renders the basis series (--patterns basis:N)")
    if method in ("auto", "one-pass") and is_basis and (light.projector is None
                                                      or not light.projector.bits):
        return "one-pass"
    if setup.rung == "local":
        raise InputError("the local rung renders the basis series in one pass only "
                         "(--patterns basis:N, no projector model)")
    return "per-pattern"


#: A weights file's captures are rendered, unless --spp or the scene file says otherwise,
#: with this many times the samples of the series it was made on: the design's evaluation
#: takes the series (its Monte Carlo noise counted as the part's variation) for the part,
#: and captures with half its noise (in std) cost none of the accuracy it reported.
CAPTURE_SPP_FACTOR = 4


def capture_spp(args, cfg, pattern_info) -> tuple:
    """(cfg, (spp, source)) of the captures of a weights file with a capture model: --spp,
    else the scene file's [render] spp, else :data:`CAPTURE_SPP_FACTOR` × the series' spp
    it records (at least the default)."""
    if getattr(args, "spp", None) is not None or cfg.source("render", "spp") != "default":
        return cfg, (cfg.render.spp, "flag" if args.spp is not None else "scene file")
    series = (pattern_info.get("series_render") or {}).get("spp")
    if not isinstance(series, int) or series < 1:
        return cfg, (cfg.render.spp, "default (the weights record no series spp)")
    spp = max(cfg.render.spp, CAPTURE_SPP_FACTOR * series)
    return cfg.replace(where="the weights' series", render={"spp": spp}), (
        spp, f"{CAPTURE_SPP_FACTOR} × the series' spp {series}")


def capture_setup(args, cfg, patterns, pattern_info):
    """(cfg, cameras, capture): the camera that captures each pattern and the projector
    that shows it. A weights file with a capture model (``design``, ``fit --budget``) is
    captured as it recorded (:func:`catadioptric.pipeline.pattern_files.replay_capture_model`: each
    capture its exposure and frames, the sensor, and the projector, which replaces the
    scene's), the flags over it; ``capture`` records the values used and their sources.
    Otherwise every pattern is captured by the scene's ``[camera]`` (flags over it) and
    ``capture`` is None. Checked before anything renders."""
    from catadioptric.pipeline.pattern_files import REPLAY_FLAGS, replay_capture_model
    names = [p.name for p in patterns]
    replay = (replay_capture_model(pattern_info, names,
                                   {k: getattr(args, k, None) for k in REPLAY_FLAGS})
              if pattern_info.get("kind") == "weights" else None)
    if replay is None:
        if getattr(args, "budget", None) is not None:
            raise InputError("--budget: the patterns record no capture model (a weights file "
                             "from 'design', or from 'fit --budget', does)")
        camera = cfg.camera.model().check()  # validated now: it is applied after rendering
        return cfg, {n: camera for n in names}, None
    for flag in ("exposure", "hdr"):
        if getattr(args, flag, None) is not None:
            raise InputError(f"--{flag}: {pattern_info['file']} records each capture's "
                             "exposure and frames (its capture model); change the total "
                             "with --budget")
    cameras, projector, used = replay
    for cam in cameras.values():
        cam.check()
    cfg, (spp, spp_source) = capture_spp(args, cfg, pattern_info)
    used["spp"] = {"value": spp, "source": spp_source}
    # the scene's own projector (the file's, before the flags, which override the weights
    # file's projector here)
    from catadioptric.pipeline.settings import load_scene_config
    scene_projector = load_scene_config(getattr(args, "scene", None)).projector
    if getattr(args, "method", "auto") in ("auto", "one-pass") and scene_projector.is_ideal:
        if not cfg.projector.is_ideal:  # set by the flags: they are the weights' projector
            cfg = cfg.replace(where="the capture model", projector={
                "bits": 0, "gamma": cfg.projector.gamma, "true_gamma": cfg.projector.gamma})
        # the captures from the basis images of one pass, each Σ_j shown(p)_j·g_j (eq. 9:
        # the series' own estimator, each cap's light sampled on its own), the file's
        # projector applied cap-level to the weights as the design models it
        used["rendered_as"] = ("the basis images in one pass, each capture Σ_j p_j·g_j of "
                               "the weights as the projector shows them (cap-level)")
    else:
        # each projector image through the device, shown by the file's projector
        cfg = cfg.replace(where=f"the capture model of {pattern_info['file']}",
                          projector={"bits": projector.bits, "gamma": projector.gamma,
                                     "true_gamma": projector.gamma})
        used["rendered_as"] = "each capture's projector image through the device"
    used["projector_model"] = projector
    if not getattr(args, "quiet", False):
        print("capturing as recorded in the weights file: " + ", ".join(
            f"{k} {v:g} ({used['sources'][k]})" for k, v in (
                ("full_well_e", used["sensor"]["full_well_e"]),
                ("read_noise_e", used["sensor"]["read_noise_e"]),
                ("adc_bits", used["sensor"]["adc_bits"]),
                ("budget_t_fw", used["budget_t_fw"]), ("bits", projector.bits),
                ("gamma", projector.gamma)))
            + "; frames " + ", ".join(f"{n} {c['frames']}" for n, c in used["captures"].items())
            + f"; spp {spp} ({spp_source})", file=sys.stderr)
    return cfg, cameras, used


def render_images(method, renderer, patterns, parts, *, quiet: bool,
                  rows_per_part: int | None = None) -> np.ndarray:
    """All pattern images (k, H, W), resumable from ``parts``."""
    n = renderer.scene.resolution
    if method == "one-pass":
        with Progress(n, "rendering (one pass)", unit="row", quiet=quiet) as bar:
            return renderer.render_basis(parts=parts, progress=bar.update,
                                         rows_per_part=rows_per_part)
    from catadioptric.simulator.files.series import render_resumable
    with Progress(len(patterns), "rendering", unit="pattern", quiet=quiet) as bar:
        return render_resumable(renderer, patterns, parts, progress=bar.update)


def cmd_render(args) -> int:
    from catadioptric.simulator.files.exr import write_series
    from catadioptric.simulator.files.io import remove_stale_temps
    from catadioptric.simulator.files.series import SeriesParts

    from catadioptric.output.mitsuba_log import collected_warnings
    from catadioptric.pipeline.renderers import make_renderer
    from catadioptric.pipeline.series import DemoSettings
    from catadioptric.pipeline.setup import basis_of, build_setup

    out = check_output_file(args.out, suffix=".exr", what="--out")
    remove_stale_temps(out)  # what a killed earlier run of this output left
    cfg = scene_config(args)
    rn = getattr(args, "read_noise", None)
    if rn is not None and 0 < rn < 0.1 and not args.quiet:
        # the flag was in units of signal 1 before it was in e⁻, as everywhere
        print(f"note: --read-noise {rn:g} is in e⁻ RMS per frame (below any sensor's); "
              "a value in units of signal 1 is that × the full well", file=sys.stderr)
    # the size first (a basis too large is refused before it is built); the patterns are
    # checked against the basis before the scene is built (a bad weights file is reported
    # at once), and before rung auto sizes the object
    basis = args.patterns.startswith("basis:")
    request = dict(spp=cfg.render.spp, one_pass=basis and args.method in ("auto", "one-pass"),
                   force=args.force, quiet=args.quiet)
    if basis:
        check_request(cfg, images=cfg.basis.m, **request)
    patterns, pattern_info = parse_patterns(args.patterns, basis_of(cfg))
    if not basis:
        check_request(cfg, images=len(patterns), **request)
    cfg, cameras, capture = capture_setup(args, cfg, patterns, pattern_info)
    combined = capture is not None and capture["rendered_as"].startswith("the basis images")
    projector = capture.pop("projector_model") if capture is not None else None
    if combined:  # the size of what is rendered: the basis in one pass
        check_request(cfg, images=cfg.basis.m, spp=cfg.render.spp, one_pass=True,
                      force=args.force, quiet=args.quiet)
    cfg, rung_choice = resolve_rung(cfg, table_path=args.rung_table, quiet=args.quiet)
    with collected_warnings(quiet=args.quiet):
        setup = build_setup(cfg)
        rendered = patterns
        if combined:
            from catadioptric.simulator.optics.patterns import basis_series
            rendered = basis_series(setup.basis)
        method = choose_method(args, setup, rendered)
        renderer = make_renderer(setup, DemoSettings.from_scene(cfg), method=method,
                                 seed=args.seed)
        # the job: everything that changes the rendered pixels (not the camera model)
        # (the sections' values, not which of them a file or flag set)
        job = {"scene": {k: v for k, v in cfg.to_dict().items()
                         if k not in ("camera", "given", "set_keys", "scene_file_keys")},
               "resolution": cfg.camera.resolution, "field_mm": cfg.camera.field_mm,
               "patterns": [p.to_dict() for p in rendered], "method": method,
               "seed": args.seed, **versions()}
        parts = SeriesParts(out + ".parts", job)
        total = (len(rendered) if method != "one-pass" else
                 len(renderer.chunks(args.rows_per_part)))
        unit = "patterns" if method != "one-pass" else "blocks of rows"
        resumed = parts.count()
        if resumed and not args.quiet:
            print(f"resuming: {resumed} of {total} {unit} on disk in {parts.folder}",
                  file=sys.stderr)
        with resumable(lambda: f"{parts.count()} of {total} {unit} saved in {parts.folder}"):
            images = render_images(method, renderer, rendered, parts, quiet=args.quiet,
                                   rows_per_part=args.rows_per_part)
    if combined:
        from catadioptric.features.design import shown
        S = shown(np.stack([p.weights for p in patterns], 1), projector)  # m × k
        images = np.tensordot(S.T, np.asarray(images, np.float64), axes=1).astype(np.float32)
    rng = np.random.default_rng([args.seed, 0xCA3E7A])
    if any(not cameras[p.name].is_ideal for p in patterns):
        images = np.stack([cameras[p.name].capture(img, rng)
                           for p, img in zip(patterns, images)])
    if not np.all(np.isfinite(images)):
        bad = int(np.sum(~np.isfinite(images)))
        raise InputError(f"the render produced {bad} non-finite values; nothing written "
                         f"(parts kept in {out}.parts for inspection)")
    meta = {
        "format": "catadioptric illumination series 1", "device": setup.geometry.to_dict(),
        "patterns": pattern_info, "pattern_list": [p.to_dict() for p in patterns],
        "rung": setup.rung, "rung_choice": rung_choice, "method": method,
        "spp": renderer.spp, "seed": args.seed,
        "scene_config": cfg.to_dict(), "scene_file": cfg.scene_file,
        "scene": setup.scene.describe(), "object": setup.obj.describe(),
        "render": renderer.describe(), "classes": list(setup.classes),
        "camera_model": capture if capture is not None else dataclasses.asdict(
            cameras[patterns[0].name]),
        "projector_model": dataclasses.asdict(projector if combined else cfg.projector),
        "labels": {"-2": "background", "-1": "mixed",
                   **{str(k): c for k, c in enumerate(setup.classes)}},
        "units": "radiance [W/(sr·m²)], relative (pattern value 1 = full projector output)",
        "versions": versions(),
    }
    with resumable(lambda: f"all {total} {unit} saved in {parts.folder}; {out} not "
                           "written"):
        write_series(out, images, [p.name for p in patterns], labels=setup.labels,
                     metadata=meta)
    parts.remove()
    if not args.quiet:
        print(f"wrote {out}: {len(patterns)} patterns, {setup.resolution}² px, {method}, "
              f"{renderer.stats.seconds:.1f} s rendering", file=sys.stderr)
    return 0


# ---------------------------------------------------------------------------------------
# info, export, mitsuba
# ---------------------------------------------------------------------------------------
def cmd_info(args) -> int:
    if args.file is None and args.scene is None:
        raise InputError("info: give a series file, or --scene FILE")
    if args.file is not None:
        from catadioptric.simulator.files.exr import read_series
        images, names, labels, meta = read_series(args.file)
        if not names:
            print(f"{args.file}: a catadioptric series with no pattern channels")
        else:
            print(f"{args.file}: {len(names)} pattern channels of {images.shape[2]}×"
                  f"{images.shape[1]} px" + (", with labels" if labels is not None else ""))
        for k in ("rung", "method", "spp", "seed"):
            if k in meta:
                print(f"{k}: {meta.get(k)}")
        if meta.get("classes"):
            print("classes:", ", ".join(meta["classes"]))
        print("device:", json.dumps(meta.get("device"), ensure_ascii=False))
        print("versions:", json.dumps(meta.get("versions"), ensure_ascii=False))
        print("channels:", " ".join(names) + (" label" if labels is not None else ""))
    if args.scene is not None or args.file is None:
        from catadioptric.pipeline.setup import build_setup
        setup = build_setup(resolve_rung(scene_config(args))[0])
        print(describe_scene(setup, caps=getattr(args, "caps", False)))
    return 0


def describe_scene(setup, *, caps: bool = False) -> str:
    from catadioptric.output.results import scene_line, table
    b = setup.basis
    c = setup.pixel_counts()
    lines = [f"scene: {setup.cfg.scene_file or 'built-in defaults'}",
             f"  {scene_line(setup)}"]
    if setup.cfg.description:
        lines.append(f"  {setup.cfg.description.strip()}")
    lines.append(table(["object", "mesh", "material", "label", "pixels seen"],
                       object_rows(setup), "objects (each seen by the camera; field "
                       f"{setup.cfg.camera.field_mm:g} mm square around F)"))
    g = setup.geometry
    lines.append(f"device: f = {g.focal_length_mm:g} mm, hole {g.hole_radius_mm:g} mm, "
                 f"θ ∈ [{g.theta_min_deg:.2f}°, {g.theta_max_deg:.2f}°]")
    lines.append(f"pixels: {c['scored']} scored, {c['mixed']} mixed, {c['background']} "
                 f"background; " + ", ".join(f"{k}: {v}" for k, v in c["per_class"].items()))
    head = (f"basis: m = {b.m} caps of δ = {math.degrees(b.delta):.4g}°"
            f"{' (overlapping)' if b.overlapping else ''}")
    if caps:
        rows = [[j, f"{math.degrees(t):.2f}", f"{math.degrees(p):.2f}"]
                for j, (t, p) in enumerate(zip(b.theta, b.phi))]
        lines.append(table(["cap", "θ [deg]", "φ [deg]"], rows, head))
    else:
        lines.append("basis: the table of its caps with --caps")
    return "\n".join(lines)


def object_rows(setup) -> list:
    """Per labelled shape: id, mesh, material, label, pixels (camera rays / supersample²)."""
    from catadioptric.pipeline.setup import object_specs
    spec = object_specs(setup.obj)
    s2 = setup.cfg.render.label_supersample ** 2
    rows = []
    for sid, k in setup.obj.shape_labels().items():
        o = spec.get(sid, {})
        mesh = o.get("mesh_file") or "(built in)"
        mat = o.get("material") if isinstance(o.get("material"), str) else (
            "(inline BSDF)" if o.get("material") else sid.removeprefix("pcb_"))
        rows.append([sid, mesh, mat, setup.classes[k], f"{setup.seen.get(sid, 0) / s2:.1f}"])
    return rows


def cmd_export(args) -> int:
    """Write DIR/scene.xml (plain Mitsuba 3), DIR/meshes/*.ply and DIR/textures/*.exr."""
    from catadioptric.simulator.files.export import write_scene_xml
    from catadioptric.simulator.optics.patterns import uniform_pattern

    from catadioptric.pipeline.setup import build_setup
    out = check_output_dir(args.out, what="--out")
    cfg = scene_config(args)
    if cfg.render.rung == "auto":  # the default: export has one rung to write
        cfg = cfg.replace(where="export", render={"rung": "distant"})
        if not args.quiet:
            print("export: the distant rung (the one export writes: the device rung's "
                  "integrators are this project's plugins)", file=sys.stderr)
    if cfg.render.rung != "distant":
        raise InputError("export writes the distant rung (an envmap holding the pattern)")
    setup = build_setup(cfg)
    setup.scene.set_pattern(uniform_pattern())
    meshes = os.path.join(out, "meshes")
    os.makedirs(meshes, exist_ok=True)
    exported = setup.obj.export_meshes(meshes)
    # face_normals: Mitsuba would otherwise compute smooth vertex normals for the boxes
    shapes = {sid: {"type": "ply", "filename": os.path.join("meshes", os.path.basename(p)),
                    "face_normals": True, "bsdf": bsdf} for sid, (p, bsdf) in exported.items()}
    write_scene_xml(os.path.join(out, "scene.xml"), setup.scene.export_dict(shapes))
    if not args.quiet:
        print(f"wrote {out}/scene.xml and {len(shapes)} PLY meshes (uniform pattern in the "
              f"envmap); render with: catadioptric mitsuba {out}/scene.xml -o image.exr",
              file=sys.stderr)
    return 0


def cmd_mitsuba(args) -> int:
    """Mitsuba's own command line with the libLLVM this package found (Debian 12's default
    one crashes the LLVM backend); the variant defaults to ``llvm_ad_mono``."""
    from catadioptric.simulator import _llvm
    _llvm.configure()
    from mitsuba.cli import _main
    argv = list(args.mitsuba_args)
    if argv[:1] == ["--"]:
        argv = argv[1:]
    if not any(a == "-m" or a.startswith("--mode") for a in argv):
        argv = ["-m", "llvm_ad_mono"] + argv
    sys.argv = ["mitsuba"] + argv
    return int(_main() or 0)


__all__ = ["cmd_render", "cmd_info", "cmd_export", "cmd_mitsuba"]
