"""Instances of a scene's part as basis series, rendered once and cached by hash.

An instance k is the scene's object with its variation seeds moved on (``obj.another(k)``:
another board's layout and textures, another part's roughness noise; k = 0 is the scene's
own object) — another part from production, for designs across instances and for
judging them on parts they never saw (``catadioptric design --scene S.toml
--train-instances N --holdout-instances K``). Each is a one-pass basis series at the
scene's ``series_spp`` with an ideal camera (the capture model is the design's), written
atomically as the series file ``render --patterns basis:N`` writes, under the hash of
everything that changes its pixels (the scene's sections, the rung, the instance, the
samples, the seed, the versions): a second request finds it and renders nothing.
"""
from __future__ import annotations

import hashlib
import json
import os

#: Held-out instances are numbered from here (k = 0 … N − 1 train), so that no training
#: instance is ever a held-out one whatever N.
HOLDOUT_FROM = 100


def instance_job(cfg, rung: str, k: int, *, spp: int, seed: int) -> dict:
    """What changes instance k's pixels (and its cache key): the scene's sections but the
    camera model, the resolution and field, the rung, k, spp, seed and the versions."""
    from catadioptric.output.results import versions
    scene = {key: v for key, v in cfg.to_dict().items()
             if key not in ("camera", "given", "set_keys", "scene_file_keys")}
    return {"scene": scene, "resolution": cfg.camera.resolution,
            "field_mm": cfg.camera.field_mm, "rung": rung, "instance": int(k),
            "spp": int(spp), "seed": int(seed), **versions()}


def instance_series(cfg, ks, *, cache: str, seed: int = 1, log=lambda *a: None) -> list[str]:
    """The paths of the basis series of instances ``ks`` of the scene ``cfg`` (its rung
    resolved as ``render`` resolves it), each rendered where ``cache`` lacks it."""
    from catadioptric.output.results import versions
    from catadioptric.pipeline.renderers import Renderers
    from catadioptric.pipeline.rung import resolve_rung
    from catadioptric.pipeline.series import DemoSettings
    from catadioptric.pipeline.setup import build_setup
    from catadioptric.simulator.files.exr import write_series
    from catadioptric.simulator.optics.patterns import basis_series
    cfg, choice = resolve_rung(cfg, quiet=True)
    base = build_setup(cfg)
    settings = DemoSettings.from_scene(cfg)
    spp = settings.series_spp
    os.makedirs(cache, exist_ok=True)
    paths = []
    for k in ks:
        job = instance_job(cfg, base.rung, k, spp=spp, seed=seed)
        key = hashlib.sha256(json.dumps(job, sort_keys=True, default=str).encode()
                             ).hexdigest()[:20]
        path = os.path.join(cache, f"instance_{k}_{key}.exr")
        paths.append(path)
        if os.path.exists(path):
            log(f"  instance {k}: {path} (cached)")
            continue
        setup = base if k == 0 else build_setup(cfg, rung=base.rung, obj=base.obj.another(k))
        log(f"  instance {k}: rendering the basis series ({setup.resolution}², spp {spp}, "
            f"the {setup.rung} rung) …")
        images = Renderers(setup, settings).series(seed + k, spp).render_basis()
        patterns = basis_series(setup.basis)
        meta = {"format": "catadioptric illumination series 1",
                "device": setup.geometry.to_dict(),
                "patterns": {"kind": "basis", "basis": setup.basis.to_dict()},
                "rung": setup.rung, "rung_choice": choice, "method": "one-pass", "spp": spp,
                "seed": seed + k, "instance": int(k), "instance_job": job,
                "scene_config": cfg.to_dict(), "scene_file": cfg.scene_file,
                "object": setup.obj.describe(), "classes": list(setup.classes),
                "labels": {"-2": "background", "-1": "mixed",
                           **{str(i): c for i, c in enumerate(setup.classes)}},
                "units": "radiance [W/(sr·m²)], relative (pattern value 1 = full projector "
                         "output)", "versions": versions()}
        write_series(path, images, [p.name for p in patterns], labels=setup.labels,
                     metadata=meta)
    return paths


__all__ = ["HOLDOUT_FROM", "instance_job", "instance_series"]
