"""The sweep's results: ``results.csv`` and ``results.json`` (with the charts'
names)."""
from __future__ import annotations

import dataclasses
import os

from .charts import charts


def write_results(out: str, spec, result) -> dict:
    import csv

    from catadioptric.simulator.files.io import atomic_path, write_json
    keys = list(spec["axes"])
    objs = []
    for o in spec["objectives"]:
        objs.append(o)
        if any(o + "_se" in r for r in result["rows"]):
            objs.append(o + "_se")
    header = keys + objs + ["seconds", "status", "error"]
    with atomic_path(os.path.join(out, "results.csv"), suffix=".csv") as tmp:
        with open(tmp, "w", newline="", encoding="utf-8") as f:
            w = csv.writer(f)
            w.writerow(header)
            for r in result["rows"]:
                w.writerow([r["point"].get(k) for k in keys] + [r.get(o) for o in objs]
                           + [r.get("seconds"), r.get("status"), r.get("error", "")])
    summary = {"sweep": {**{k: v for k, v in spec.items() if k != "base_config"},
                         "settings": dataclasses.asdict(spec["settings"])},
               "rows": result["rows"], "seconds": result["seconds"],
               "engine": {k: v for k, v in result.items() if k not in ("rows", "seconds")},
               "failed": sum(r["status"] != "ok" for r in result["rows"])}
    summary["charts"] = charts(out, spec, result["rows"])
    write_json(os.path.join(out, "results.json"), summary)
    return summary
