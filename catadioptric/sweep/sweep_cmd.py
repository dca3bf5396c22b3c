"""``catadioptric sweep``: load and check the sweep file, run it (:mod:`.sweep`), write
``results.csv``, ``results.json`` and the charts."""
from __future__ import annotations

import sys

from catadioptric.output.paths import check_output_dir


def cmd_sweep(args) -> int:
    from catadioptric.output.results import table
    from catadioptric.sweep import load_sweep, run_sweep, write_results
    spec = load_sweep(args.config)  # every error before anything starts
    out = check_output_dir(args.out, what="--out")
    log = (lambda *a: None) if args.quiet else (
        lambda *a: print(*a, file=sys.stderr, flush=True))
    result = run_sweep(spec, out, address=args.address, workers=args.workers,
                       serial=args.serial, log=log, progress=not args.quiet)
    summary = write_results(out, spec, result)
    if not args.quiet:
        keys = list(spec["axes"])
        rows = [[*(r["point"].get(k) for k in keys),
                 *(f"{r[o]:.4g}" if r["status"] == "ok" else "—" for o in spec["objectives"]),
                 r["status"]] for r in result["rows"]]
        print(table(keys + spec["objectives"] + ["status"], rows, spec["name"]),
              file=sys.stderr)
        print(f"wrote {out}/results.csv ({len(rows)} points, {summary['failed']} failed, "
              f"{result['seconds']:.0f} s)", file=sys.stderr)
    return 0
