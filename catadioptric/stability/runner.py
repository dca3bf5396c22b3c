"""Every requested map, the scene rendered once for those that share it."""
from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from catadioptric.simulator.capture.budget import Sensor, exposures, predicted_variance

from .basis import map_basis
from .camera import map_camera, map_cancellation
from .config import MAPS, StabilityConfig
from .device import map_device
from .fda import map_clustering, map_fda
from .projector import map_projector
from .rendered import render_scene


def run_stability(cfg_scene: dict, sc: StabilityConfig, *, log=lambda *a: None) -> dict:
    """Every requested map; returns ``{"maps": {letter: results}, "boundaries": …}``."""
    sc.check()
    t_all = time.perf_counter()
    out, timings = {}, {}
    rd = None
    if set(sc.maps) & set("abdeg"):
        t0 = time.perf_counter()
        log("rendering the scene once …")
        rd = render_scene(cfg_scene, sc, log=log)
        timings["render"] = round(time.perf_counter() - t0, 1)
        out["render"] = rd.describe
        # the render noise must be well below the camera noise of the grid
        sensor = Sensor(full_well=max(sc.full_well), read_noise=min(sc.read_noise))
        cam = math.sqrt(np.mean(predicted_variance(rd.U, t=exposures(1, sc.budget),
                                                   sensor=sensor, r_ref=rd.r_ref)))
        series_cam = math.sqrt(np.mean(predicted_variance(
            rd.G[:, 0], t=exposures(rd.G.shape[1], sc.budget), sensor=sensor, r_ref=rd.r_ref)))
        render = float(np.sqrt(np.mean(rd.G_noise[:, 0] ** 2)))
        out["render"]["render_vs_camera_noise"] = {
            "series_render_noise": render, "series_camera_noise_least": series_cam,
            "ratio": render / series_cam, "uniform_camera_noise_least": cam,
            "ok": bool(render < 0.5 * series_cam)}
    steps = {"a": lambda: map_camera(rd, sc, log=log), "b": lambda: map_projector(rd, sc, log=log),
             "c": lambda: map_device(cfg_scene, sc, log=log),
             "d": lambda: map_fda(rd, sc, log=log),
             "e": lambda: map_cancellation(rd, sc, log=log),
             "f": lambda: map_basis(cfg_scene, sc, log=log),
             "g": lambda: map_clustering(rd, sc, log=log)}
    for letter in MAPS:
        if letter in sc.maps:
            t0 = time.perf_counter()
            log(f"map ({letter}) …")
            out[letter] = steps[letter]()
            timings[letter] = round(time.perf_counter() - t0, 1)
    timings["total"] = round(time.perf_counter() - t_all, 1)
    return {"maps": {k: v for k, v in out.items() if k in MAPS},
            "render": out.get("render"),
            "boundaries": {k: v["boundary"] for k, v in out.items() if k in MAPS},
            "config": dataclasses.asdict(sc), "timings_s": timings}
