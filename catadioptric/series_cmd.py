"""``catadioptric render``, ``info``, ``export``, ``fit``, ``score`` and ``mitsuba``:
illumination series as OpenEXR files, patterns fitted from them, score images, and the scene
as plain Mitsuba (PLY + XML).

Every input is checked before anything renders: the scene file, the patterns, the camera
model (applied after rendering), the output path, and the size of the request
(:func:`catadioptric.config.estimate`, refused above :data:`catadioptric.config.LIMITS`
unless ``--force``).
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import sys

import numpy as np

from catadioptric.simulator.errors import InputError

from .config import LIMITS, ConfigError, check, estimate, load_scene_config
from .outputs import versions
from .paths import check_output_dir, check_output_file
from .progress import Progress, resumable


# ---------------------------------------------------------------------------------------
# patterns
# ---------------------------------------------------------------------------------------
def read_weights(spec: str) -> tuple[np.ndarray, dict]:
    """Weights over the basis from a file: ``.npy``, ``.json`` (an array of rows, or an
    object with ``weights`` as written by ``catadioptric fit``), or text (``.csv``: commas).
    Returns (k × m array, the JSON object's other keys)."""
    if not os.path.isfile(spec):
        raise InputError(f"--patterns: expected 'uniform', 'basis:N' or a weights file; "
                         f"no such file: {spec}")
    extra = {}
    try:
        if spec.endswith(".npy"):
            w = np.load(spec, allow_pickle=False)
        elif spec.endswith(".json"):
            with open(spec, encoding="utf-8") as f:
                obj = json.load(f)
            if isinstance(obj, dict):
                if "weights" not in obj:
                    raise InputError(f"--patterns: {spec} has no 'weights' key")
                extra = {k: v for k, v in obj.items() if k != "weights"}
                obj = obj["weights"]
            w = np.asarray(obj, dtype=float)
        else:
            import warnings
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # numpy warns on empty files
                w = np.loadtxt(spec, delimiter="," if spec.endswith(".csv") else None,
                               ndmin=2)
    except InputError:
        raise
    except (ValueError, TypeError, EOFError, OSError, UnicodeDecodeError) as e:
        # empty (EOFError), truncated or malformed files, and JSON whose 'weights' is not
        # a table of numbers (TypeError)
        raise InputError(f"--patterns: cannot read weights from {spec} "
                         f"({type(e).__name__}: {e})") from None
    try:
        w = np.atleast_2d(np.asarray(w, dtype=float))
    except (ValueError, TypeError) as e:
        raise InputError(f"--patterns: {spec} holds no table of numbers ({e})") from None
    names = extra.get("names")
    if names is not None and not (isinstance(names, list)
                                  and all(isinstance(n, str) and n for n in names)):
        raise InputError(f"--patterns: {spec}: 'names' must be a list of non-empty strings")
    if w.ndim != 2 or w.size == 0:
        raise InputError(f"--patterns: {spec} holds no k × m weights (shape {w.shape})")
    if not np.all(np.isfinite(w)):
        raise InputError(f"--patterns: {spec} holds non-finite weights")
    return w, extra


def parse_patterns(spec: str, basis):
    """``uniform``, ``basis:N`` or a weights file (k × m). Every row becomes emittable:
    a non-negative row is scaled into the projector range (peak 1, its scale kept), a signed
    row is split into a ± pair (eqs. 15–16).

    Returns (patterns, description for the metadata)."""
    from catadioptric.simulator.patterns import Pattern, basis_series, split_pattern, uniform_pattern

    if spec == "uniform":
        return [uniform_pattern()], {"kind": "uniform"}
    if spec.startswith("basis:"):
        return basis_series(basis), {"kind": "basis", "basis": basis.to_dict()}
    w, extra = read_weights(spec)
    fitted = extra.get("basis")
    if isinstance(fitted, dict) and "theta_deg" in fitted:
        same = (len(fitted["theta_deg"]) == basis.m and np.allclose(
            np.radians(fitted["theta_deg"]), basis.theta, atol=1e-6) and np.allclose(
            np.radians(fitted["phi_deg"]), basis.phi, atol=1e-6))
        if not same:
            raise InputError(f"--patterns: {spec} was fitted on another basis (other device "
                             "or caps) than the scene's")
    if w.shape[1] != basis.m:
        raise InputError(f"--patterns: {spec} holds weights of shape {w.shape}; expected "
                         f"(k, m = {basis.m}) for the scene's basis")
    names = extra.get("names") or [f"w{i:03d}" for i in range(w.shape[0])]
    if len(names) != w.shape[0] or len(set(names)) != len(names):
        raise InputError(f"--patterns: {spec}: 'names' must be {w.shape[0]} unique names")
    patterns, rows = [], []
    for name, row in zip(names, w):
        if np.all(row >= 0):
            if not np.any(row > 0):
                raise InputError(f"--patterns: row {name!r} of {spec} is all zero")
            scale = basis.max_radiance(row)
            if not (math.isfinite(scale) and scale > 0):
                raise InputError(f"--patterns: row {name!r} of {spec} cannot be scaled into "
                                 "the projector range")
            patterns.append(Pattern(name, row / scale))
            rows.append({"name": name, "kind": "single", "scale": scale,
                         "parts": [name], "weights": row.tolist()})
        else:
            pair = split_pattern(row, basis, name=name)
            if not all(math.isfinite(v) for v in (pair.scale_pos, pair.scale_neg)):
                raise InputError(f"--patterns: row {name!r} of {spec} cannot be scaled")
            patterns += pair.patterns
            rows.append({"name": name, "kind": "pair", "scale_pos": pair.scale_pos,
                         "scale_neg": pair.scale_neg,
                         "parts": [p.name for p in pair.patterns], "weights": row.tolist()})
    info = {"kind": "weights", "file": os.path.abspath(spec), "rows": rows,
            "basis": basis.to_dict(), **{k: v for k, v in extra.items() if k != "names"}}
    return patterns, info


# ---------------------------------------------------------------------------------------
# render
# ---------------------------------------------------------------------------------------
#: The plain values that override a scene file's keys (the commands' flags of the same
#: names): name → (section, key).
SCENE_OVERRIDES = {
    "res": ("camera", "resolution"), "spp": ("render", "spp"),
    "delta": ("basis", "delta_deg"), "rung": ("render", "rung"),
    "exposure": ("camera", "exposure"), "full_well": ("camera", "full_well"),
    "read_noise": ("camera", "read_noise"), "bit_depth": ("camera", "bit_depth"),
    "projector_gamma": ("projector", "gamma"), "projector_bits": ("projector", "bits"),
    "focal_length": ("device", "focal_length_mm"), "hole_radius": ("device", "hole_radius_mm"),
}


def configure(scene: str | None = None, *, patterns: str = "", hdr: str | None = None,
              **values) -> dict:
    """The scene file ``scene`` (None: the defaults) with plain-value overrides, validated.

    ``values``: names of :data:`SCENE_OVERRIDES` (None leaves the file's value); ``hdr``:
    comma-separated exposures; ``patterns``: ``basis:N`` sets m, a weights file from ``fit``
    sets the basis it was fitted on."""
    unknown = set(values) - set(SCENE_OVERRIDES)
    if unknown:
        raise TypeError(f"configure(): unknown override(s) {sorted(unknown)}")
    cfg = load_scene_config(scene)
    for name, (section, key) in SCENE_OVERRIDES.items():
        if values.get(name) is not None:
            cfg[section][key] = values[name]
    if hdr:
        try:
            cfg["camera"]["hdr_exposures"] = [float(x) for x in hdr.split(",")]
        except ValueError:
            raise ConfigError(f"--hdr: expected comma-separated exposures, got "
                              f"{hdr!r}") from None
    patterns = patterns or ""
    if patterns.endswith(".json") and os.path.isfile(patterns):
        # a weights file from `fit` carries its basis: render over that basis
        _, extra = read_weights(patterns)
        b = extra.get("basis")
        if isinstance(b, dict) and "theta_deg" in b:
            m, delta = len(b["theta_deg"]), float(b["delta_deg"])
            given = values.get("delta")
            if given is not None and not math.isclose(given, delta):
                raise ConfigError(f"--delta {given} differs from the δ = {delta:g}° of "
                                  f"the basis {patterns} was fitted on")
            cfg["basis"]["m"], cfg["basis"]["delta_deg"] = m, delta
    if patterns.startswith("basis:"):
        try:
            cfg["basis"]["m"] = int(patterns.split(":", 1)[1])
        except ValueError:
            raise ConfigError(f"--patterns {patterns}: expected basis:N with an integer "
                              "N") from None
    return check(cfg, "command line")


def scene_config(args) -> dict:
    """The command line's scene (the command layer's adapter of :func:`configure`: the
    parsed flags a command has)."""
    return configure(getattr(args, "scene", None), patterns=getattr(args, "patterns", ""),
                     hdr=getattr(args, "hdr", None),
                     **{k: getattr(args, k, None) for k in SCENE_OVERRIDES})


def camera_model(cfg):
    from catadioptric.simulator.camera import CameraModel
    c = cfg["camera"]
    return CameraModel(exposure=c["exposure"], full_well=c["full_well"],
                       read_noise=c["read_noise"], bit_depth=c["bit_depth"],
                       hdr_exposures=tuple(c["hdr_exposures"]))


def check_request(cfg, *, images: int, spp: int, one_pass: bool, force: bool, quiet: bool):
    """Refuse a request far beyond the machine (unless ``force``); say what a long one
    will cost."""
    res, m = cfg["camera"]["resolution"], cfg["basis"]["m"]
    est = estimate(cfg, images=images, spp=spp, one_pass=one_pass)
    over = []
    if res > LIMITS["resolution"]:
        over.append(f"resolution {res} > {LIMITS['resolution']}")
    if m > LIMITS["m"]:
        over.append(f"m = {m} > {LIMITS['m']} basis patterns")
    if est["seconds"] > LIMITS["seconds"]:
        over.append(f"≈ {est['seconds'] / 3600:.1f} h > {LIMITS['seconds'] / 3600:g} h")
    if est["memory_gb"] > LIMITS["memory_gb"]:
        over.append(f"≈ {est['memory_gb']:.1f} GB > {LIMITS['memory_gb']:g} GB of memory")
    if over and not force:
        raise InputError("request too large (" + "; ".join(over) + f"; estimated "
                         f"{est['seconds'] / 60:.0f} min, {est['memory_gb']:.1f} GB on 2 cores)"
                         "; reduce it, or pass --force")
    if not quiet and est["seconds"] > 30:
        print(f"estimate: ≈ {est['seconds'] / 60:.1f} min, {est['memory_gb']:.1f} GB "
              f"(2 CPU cores)", file=sys.stderr)
    return est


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
    if method in ("auto", "one-pass") and is_basis and light.projector is None:
        return "one-pass"
    if setup.rung == "local":
        raise InputError("the local rung renders the basis series in one pass only "
                         "(--patterns basis:N, no projector model)")
    return "per-pattern"


def render_images(method, renderer, patterns, parts, *, quiet: bool,
                  rows_per_part: int | None = None) -> np.ndarray:
    """All pattern images (k, H, W), resumable from ``parts``."""
    n = renderer.scene.resolution
    if method == "one-pass":
        with Progress(n, "rendering (one pass)", unit="row", quiet=quiet) as bar:
            return renderer.render_basis(parts=parts, progress=bar.update,
                                         rows_per_part=rows_per_part)
    from catadioptric.simulator.series import render_resumable
    with Progress(len(patterns), "rendering", unit="pattern", quiet=quiet) as bar:
        return render_resumable(renderer, patterns, parts, progress=bar.update)


def choose_rung(cfg, *, bound: float, table_path: str | None, quiet: bool) -> dict:
    """``--rung auto``: the cheapest rung whose measured error for the scene's object size is
    within ``bound`` — the distant rung where the stability map (c) found the distant series
    within ``bound`` (relative RMS) of the device's over a disk as large as the object, else
    the device. The object's radius is the largest distance from F of a labelled pixel."""
    import importlib.resources

    from .workflow import build_setup
    if table_path is None:
        ref = importlib.resources.files("catadioptric").joinpath("data/rung_errors.json")
        table_path = str(ref)
    if not os.path.isfile(table_path):
        raise InputError(f"--rung auto needs the rung error table {table_path}; make it with "
                         "`catadioptric stability --maps c` (DIR/rung_errors.json) and pass "
                         "--rung-table")
    try:
        with open(table_path, encoding="utf-8") as f:
            table = json.load(f)["table"]
        table = {f: {a: c for a, c in by_a.items() if c} for f, by_a in table.items()}
        table = {f: by_a for f, by_a in table.items() if by_a}
    except (ValueError, KeyError, TypeError, AttributeError):
        raise InputError(f"--rung-table {table_path}: not a rung error table (write one with "
                         "`catadioptric stability --maps c`)") from None
    if not table:
        raise InputError(f"--rung-table {table_path}: the table holds no entries")
    probe = {**cfg, "render": {**cfg["render"], "rung": "distant"},
             "camera": {**cfg["camera"], "resolution": min(cfg["camera"]["resolution"], 64)}}
    setup = build_setup(probe)
    pts = setup.scene.pixel_points(1)[:, :, 0, :].reshape(-1, 2)
    lab = setup.labels.ravel()
    if not np.any(lab >= 0):
        raise InputError("--rung auto: the scene has no labelled pixels to size the object by")
    radius = float(np.hypot(pts[lab >= 0, 0], pts[lab >= 0, 1]).max())
    from catadioptric.simulator.device import DeviceOptics
    f0 = cfg["device"]["focal_length_mm"]
    a0 = DeviceOptics.from_dict(cfg["optics"]).mirror_alpha
    fk = min(table, key=lambda k: abs(float(k) - f0))
    ak = min(table[fk], key=lambda k: abs(float(k) - a0))
    curve = sorted((float(r), e) for r, e in table[fk][ak].items())
    rs, es = zip(*curve)
    err = float(np.interp(radius, rs, es))
    extrapolated = radius > rs[-1]
    rung = "distant" if err <= bound and not extrapolated else "device"
    choice = {"rung": rung, "object_radius_mm": round(radius, 3), "distant_error": round(err, 4),
              "bound": bound, "table": os.path.abspath(table_path),
              "table_entry": {"focal_length_mm": float(fk), "alpha": float(ak)},
              "extrapolated": extrapolated}
    if not quiet:
        print(f"--rung auto: object radius {radius:.1f} mm → distant-rung error {err:.3f} "
              f"({'beyond the table, ' if extrapolated else ''}f {fk} mm, α {ak}); bound "
              f"{bound:g} → {rung} rung", file=sys.stderr)
    return choice


def cmd_render(args) -> int:
    from catadioptric.simulator.exr import write_series
    from catadioptric.simulator.io import remove_stale_temps
    from catadioptric.simulator.series import SeriesParts

    from .mitsuba_log import collected_warnings
    from .workflow import DemoSettings, basis_of, build_setup, make_renderer

    out = check_output_file(args.out, suffix=".exr", what="--out")
    remove_stale_temps(out)  # what a killed earlier run of this output left
    auto = getattr(args, "rung", None) == "auto"
    if auto:
        args.rung = None
    cfg = scene_config(args)
    rung_choice = None
    if auto:
        rung_choice = choose_rung(cfg, bound=args.rung_error, table_path=args.rung_table,
                                  quiet=args.quiet)
        cfg["render"]["rung"] = rung_choice["rung"]
    camera = camera_model(cfg).check()  # validated now: it is applied after rendering
    images_requested = (cfg["basis"]["m"] if args.patterns.startswith("basis:") else None)
    check_request(cfg, images=images_requested or 8, spp=cfg["render"]["spp"],
                  one_pass=args.patterns.startswith("basis:"), force=args.force,
                  quiet=args.quiet)
    # the patterns are checked against the basis before the scene is built (a bad weights
    # file is reported at once)
    patterns, pattern_info = parse_patterns(args.patterns, basis_of(cfg))
    with collected_warnings(quiet=args.quiet):
        setup = build_setup(cfg)
        method = choose_method(args, setup, patterns)
        renderer = make_renderer(setup, DemoSettings.from_scene(cfg), method=method,
                                 seed=args.seed)
        # the job: everything that changes the rendered pixels (not the camera model)
        job = {"scene": {k: v for k, v in cfg.items() if k != "camera"},
               "resolution": cfg["camera"]["resolution"], "field_mm": cfg["camera"]["field_mm"],
               "patterns": [p.to_dict() for p in patterns], "method": method,
               "seed": args.seed, **versions()}
        parts = SeriesParts(out + ".parts", job)
        total = (len(patterns) if method != "one-pass" else
                 len(renderer.chunks(args.rows_per_part)))
        unit = "patterns" if method != "one-pass" else "blocks of rows"
        resumed = parts.count()
        if resumed and not args.quiet:
            print(f"resuming: {resumed} of {total} {unit} on disk in {parts.folder}",
                  file=sys.stderr)
        with resumable(lambda: f"{parts.count()} of {total} {unit} saved in {parts.folder}"):
            images = render_images(method, renderer, patterns, parts, quiet=args.quiet,
                                   rows_per_part=args.rows_per_part)
    if not camera.is_ideal:
        rng = np.random.default_rng([args.seed, 0xCA3E7A])
        images = np.stack([camera.capture(img, rng) for img in images])
    if not np.all(np.isfinite(images)):
        bad = int(np.sum(~np.isfinite(images)))
        raise InputError(f"the render produced {bad} non-finite values; nothing written "
                         f"(parts kept in {out}.parts for inspection)")
    meta = {
        "format": "catadioptric illumination series 1", "device": setup.geometry.to_dict(),
        "patterns": pattern_info, "pattern_list": [p.to_dict() for p in patterns],
        "rung": setup.rung, "rung_choice": rung_choice, "method": method,
        "spp": renderer.spp, "seed": args.seed,
        "scene_config": cfg, "scene_file": cfg.get("scene_file"),
        "scene": setup.scene.describe(), "object": setup.obj.describe(),
        "render": renderer.describe(), "classes": list(setup.classes),
        "camera_model": dataclasses.asdict(camera),
        "projector_model": dict(cfg["projector"]),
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
        from catadioptric.simulator.exr import read_series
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
        from .workflow import build_setup
        setup = build_setup(scene_config(args))
        print(describe_scene(setup, caps=getattr(args, "caps", False)))
    return 0


def describe_scene(setup, *, caps: bool = False) -> str:
    from .outputs import scene_line, table
    b = setup.basis
    c = setup.pixel_counts()
    lines = [f"scene: {setup.cfg.get('scene_file') or 'built-in defaults'}",
             f"  {scene_line(setup)}"]
    if setup.cfg.get("description"):
        lines.append(f"  {setup.cfg['description'].strip()}")
    lines.append(table(["object", "mesh", "material", "label", "pixels seen"],
                       object_rows(setup), "objects (each seen by the camera; field "
                       f"{setup.cfg['camera']['field_mm']:g} mm square around F)"))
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
    from .workflow import object_specs
    spec = object_specs(setup.obj)
    s2 = setup.cfg["render"]["label_supersample"] ** 2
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
    from catadioptric.simulator.export import write_scene_xml
    from catadioptric.simulator.patterns import uniform_pattern

    from .workflow import build_setup
    out = check_output_dir(args.out, what="--out")
    cfg = scene_config(args)
    if cfg["render"]["rung"] != "distant":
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


# ---------------------------------------------------------------------------------------
# fit and score
# ---------------------------------------------------------------------------------------
def cmd_fit(args) -> int:
    """Fit FDA/PCA/NMF/FS on a rendered basis series; write the weights (k × m) as JSON
    that ``render --patterns`` takes."""
    from catadioptric.features import FDA, NMF, PCA
    from catadioptric.features.selection import ForwardSelection
    from catadioptric.simulator.exr import read_series
    from catadioptric.simulator.io import write_json

    out = check_output_file(args.out, suffix=".json", what="--out")
    images, names, labels, meta = read_series(args.series)
    basis = (meta.get("patterns") or {}).get("basis")
    if (meta.get("patterns") or {}).get("kind") != "basis" or not names:
        raise InputError(f"--series {args.series}: not a basis series (render it with "
                         "--patterns basis:N)")
    G = images.reshape(len(names), -1).T.astype(np.float64)
    need_labels = args.method in ("fda", "fs")
    if labels is None and need_labels:
        raise InputError(f"--series {args.series} has no label channel; {args.method} "
                         "needs labels")
    lab = labels.ravel() if labels is not None else np.zeros(G.shape[0], int)
    mask = lab >= 0
    X, y = G[mask], lab[mask]
    if need_labels and np.unique(y).size < 2:
        raise InputError(f"--series {args.series}: fewer than two labelled classes")
    m = G.shape[1]
    l = args.components
    if args.method == "fda":
        est = FDA(n_components=l, shrinkage=args.shrinkage,
                  class_weight=args.class_weight).fit(X, y)
    elif args.method == "pca":
        est = PCA(n_components=l or 3).fit(X)
    elif args.method == "nmf":
        est = NMF(n_components=l or 3).fit(X)
    else:
        est = ForwardSelection(n_features=l or 4, random_state=args.seed).fit(X, y)
    W = est.loadings_.T
    prefix = {"fda": "fda_", "pca": "pca_", "nmf": "nmf_", "fs": "fs_"}[args.method]
    names_out = [f"{prefix}{k + 1}" for k in range(W.shape[0])]
    report = None
    if labels is not None and np.unique(y).size >= 2:
        from catadioptric.features.evaluation import feature_report
        report = feature_report(X, y, est, classes=meta.get("classes"), seed=args.seed)
    write_json(out, {"method": args.method, "components": int(W.shape[0]),
                     "names": names_out, "weights": W.tolist(), "m": m, "basis": basis,
                     "series": os.path.abspath(args.series),
                     "classes": meta.get("classes"), "evaluation": report,
                     "parameters": est.get_params(), "versions": versions()})
    if not args.quiet:
        print(f"wrote {out}: {W.shape[0]} {args.method.upper()} pattern(s) over m = {m}",
              file=sys.stderr)
        print(fit_lines(report, names_out), file=sys.stderr)
    return 0


def fit_lines(report, names) -> str:
    """The console's account of a fit: accuracy and recall, and each pattern's sides."""
    if report is None:
        return "no labelled classes in the series: no accuracy to report"
    from .outputs import table
    acc, rec = report["accuracy"], report["recall"]
    classes = list(rec["kmeans"])
    rows = [[clf, f"{acc[clf]:.4f}", *(f"{rec[clf][c]:.4f}" for c in classes)]
            for clf in acc]
    lines = [table(["classifier", "accuracy", *(f"recall {c}" for c in classes)], rows,
                   f"cross-validated ({report['protocol']})")]
    for n, sd in zip(names, report["sides"]):
        lines.append(f"{n}: + side {sd['positive']}, − side {sd['negative']} (class means "
                     + ", ".join(f"{c} {v:.4g}" for c, v in sd["class_means"].items()) + ")")
    return "\n".join(lines)


def score_images(images, names, meta) -> tuple[np.ndarray, list[str]]:
    """Score images of a rendered weights file: s·g(L) for a non-negative row, s⁺g(L⁺) −
    s⁻g(L⁻) for a ± pair (eqs. 14–16)."""
    info = meta.get("patterns") or {}
    if info.get("kind") != "weights" or not info.get("rows"):
        raise InputError("not a rendered weights file (render it with --patterns w.json)")
    by_name = dict(zip(names, images))
    scores, out_names = [], []
    for row in info["rows"]:
        missing = [p for p in row["parts"] if p not in by_name]
        if missing:
            raise InputError(f"channels {missing} of pattern {row['name']!r} are missing")
        if row["kind"] == "single":
            s = row["scale"] * by_name[row["parts"][0]]
        else:
            s = 0.0
            for part in row["parts"]:
                sign, scale = ((1.0, row["scale_pos"]) if part.endswith("+")
                               else (-1.0, row["scale_neg"]))
                s = s + sign * scale * by_name[part]
        scores.append(np.asarray(s, np.float32))
        out_names.append(row["name"])
    return np.stack(scores), out_names


def cmd_score(args) -> int:
    """A rendered pattern file → score images: ``DIR/scores.exr`` and one PNG per score."""
    from catadioptric.simulator.exr import read_series, write_series

    from . import figures
    out = check_output_dir(args.out, what="--out")
    images, names, labels, meta = read_series(args.series)
    scores, score_names = score_images(images, names, meta)
    field = meta.get("scene", {}).get("field_mm", 18.0)
    write_series(os.path.join(out, "scores.exr"), scores, score_names, labels=labels,
                 metadata={"format": "catadioptric score images 1", "source": os.path.abspath(
                     args.series), "rows": meta["patterns"]["rows"], "units":
                     "score [W/(sr·m²)], relative", "versions": versions()})
    classes = meta.get("classes")
    for s, n in zip(scores, score_names):
        figures.labelled_score(os.path.join(out, f"{n}.png"), s, labels, classes,
                               field_mm=field, title=f"score {n}")
    report = score_report(scores, labels, classes)
    if report is not None:
        from catadioptric.simulator.io import write_json
        write_json(os.path.join(out, "scores.json"), report)
    if not args.quiet:
        print(f"wrote {os.path.join(out, 'scores.exr')} and {len(scores)} PNGs"
              + (" and scores.json" if report is not None else ""), file=sys.stderr)
        if report is not None:
            print(fit_lines(report, score_names), file=sys.stderr)
    return 0


def score_report(scores, labels, classes):
    """With the series' label channel: how well the captured scores separate the classes
    (cross-validated k-means and linear classifier on the score images themselves, and the
    class means of each score); None without labels."""
    if labels is None:
        return None
    from catadioptric.features.evaluation import feature_report
    lab = np.asarray(labels).ravel()
    keep = lab >= 0
    if np.unique(lab[keep]).size < 2:
        return None
    Z = np.stack([s.ravel() for s in scores], 1)[keep]
    return feature_report(Z, lab[keep], None, classes=classes)


__all__ = ["cmd_render", "cmd_info", "cmd_export", "cmd_fit", "cmd_score", "cmd_mitsuba",
           "parse_patterns", "scene_config"]
