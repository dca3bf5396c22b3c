"""``catadioptric score --series R.exr``: the captures ``render --patterns w.json`` wrote →
the feature images as the weights file defines them, and, with labels, the weights' recorded
classifier's accuracy and per-class recall (± SE); ``--refit`` instead cross-validates
k-means and a linear classifier refitted on the feature images themselves."""
from __future__ import annotations

import sys

from catadioptric.output.feature_images import report_lines, write_feature_images
from catadioptric.output.paths import check_output_dir
from catadioptric.pipeline.inspection import recorded_report, refit_report


def cmd_score(args) -> int:
    from catadioptric.simulator.files.exr import read_series

    from catadioptric.pipeline.inspection import image_features
    out = check_output_dir(args.out, what="--out")
    images, names, labels, meta = read_series(args.series)
    info = meta.get("patterns") or {}
    F, fnames = image_features(images, names, info)
    note = replayed_note(meta)
    refit = args.refit or (labels is not None and info.get("classifier") is None)
    if refit and not args.refit and not args.quiet:
        print(f"{args.series}: its weights record no classifier: cross-validated refit on "
              "the feature images (--refit)", file=sys.stderr)
    report = (refit_report(F, labels, meta.get("classes")) if refit else
              recorded_report(F, labels, info, meta.get("classes")))
    written = write_feature_images(out, F, fnames, labels, meta, report, source=args.series,
                            extra={"rows": info.get("rows"),
                                   "combination": info.get("combination"),
                                   "captured_with": meta.get("camera_model")})
    if not args.quiet:
        if note:
            print(note, file=sys.stderr)
        print(f"wrote {', '.join(written)} in {out}", file=sys.stderr)
        if report is not None:
            print(report_lines(report), file=sys.stderr)
    return 0


def replayed_note(meta: dict) -> str:
    """One line where the captures were rendered with flags over the file's capture model."""
    used = meta.get("camera_model")
    if not isinstance(used, dict) or "sources" not in used:
        return ""
    flags = sorted(k for k, v in used["sources"].items() if v != "weights file")
    return (f"note: captured with flags over the weights file's capture model ({', '.join(flags)}): "
            "its classifier was fitted under the recorded one" if flags else "")
