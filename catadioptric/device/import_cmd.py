"""``catadioptric import IMAGES… --labels MASK --classes 0=a,1=b --out S.exr``: captured
basis images (a folder, files or globs, in name order; or a CSV or TOML ``--manifest`` of
file, cap, exposure, gain, where a cap's several rows are a bracket) with a label mask become a series file that ``fit``, ``design``, ``score``,
``inspect`` and ``stability`` read unchanged (:mod:`catadioptric.pipeline.captured`). The
basis is the scene's (``--scene``; ``--m``, ``--delta`` over it); the corrections and the
provenance of every file (path, SHA-256, cap, exposure) go into its metadata."""
from __future__ import annotations

import sys

import numpy as np

from catadioptric.output.paths import check_output_file


def cmd_import(args) -> int:
    from catadioptric.simulator.errors import InputError
    from catadioptric.simulator.files.exr import write_series
    from catadioptric.simulator.optics.patterns import basis_series

    from catadioptric.output.results import versions
    from catadioptric.pipeline.captured import (image_files, import_series, labels_from_mask,
                                                parse_classes, read_manifest)
    from catadioptric.pipeline.request import configure
    out = check_output_file(args.out, suffix=".exr", what="--out")
    if args.manifest and args.images:
        raise InputError("give the captures as IMAGES or as --manifest, not both")
    if args.manifest:
        entries = read_manifest(args.manifest)
    elif args.images:
        entries = [{"file": f, "cap": k, "exposure": None}
                   for k, f in enumerate(image_files(args.images))]
    else:
        raise InputError("no captures: give IMAGES (a folder, files or globs) or --manifest")
    cfg = configure(args.scene, delta=args.delta,
                    patterns=f"basis:{args.m}" if args.m else "")
    basis = cfg.basis.patterns(cfg.device)
    G, saturated, record = import_series(entries, m=basis.m, gamma=args.gamma,
                                         dark=args.dark, flat=args.flat,
                                         mask_saturated=args.mask_saturated)
    labels, classes = labels_from_mask(args.labels, G.shape[1:], parse_classes(args.classes),
                                       args.background)
    labels[saturated & (labels >= 0)] = -1  # not scored: saturated in some capture
    if np.unique(labels[labels >= 0]).size < 1:
        raise InputError(f"--labels {args.labels}: no scored pixel is left")
    names = [p.name for p in basis_series(basis)]
    write_series(out, G, names, labels=labels, metadata={
        "format": "catadioptric series 1", "method": "captured",
        "patterns": {"kind": "basis", "basis": basis.to_dict()}, "classes": classes,
        "captured": record, "device": cfg.device.to_dict(),
        "scene_file": cfg.scene_file,
        "units": "relative radiance as the camera measured it (one global gain from the "
                 "simulator's [W/(sr·m²)] relative)",
        "labels": {"file": args.labels, "classes": args.classes,
                   "background": args.background},
        "versions": versions()})
    if not args.quiet:
        counts = ", ".join(f"{c}: {int((labels == k).sum())}" for k, c in enumerate(classes))
        print(f"imported {basis.m} captures ({G.shape[2]}×{G.shape[1]} px; {counts} px; "
              f"{record['corrections']['saturated_pixels_unscored']} saturated px "
              f"unscored) into {out}", file=sys.stderr)
    return 0


__all__ = ["cmd_import"]
