"""The camera and projector a capture model is made for (``design``, ``fit --budget``):
the flags, else a scene file's ``[camera]`` and ``[projector]``, else the defaults of the
budget studies; each with where it came from. Read noise is in e⁻ everywhere."""
from __future__ import annotations

from catadioptric.simulator.errors import InputError


#: The camera a design assumes where neither a flag nor the scene file gives one.
DEFAULT_CAMERA = {"full_well": 1e4, "read_noise": 8.0, "adc_bits": 12}


def capture_camera(args) -> tuple[dict, str]:
    """(full_well [e⁻], read_noise [e⁻], adc_bits) from the flags, else the scene file's
    [camera] (where it models a sensor: full_well > 0; read_noise_e, bit_depth), else
    :data:`DEFAULT_CAMERA`; and where they came from."""
    cam, source = dict(DEFAULT_CAMERA), "defaults"
    if args.scene is not None:
        from catadioptric.pipeline.settings import load_scene_config
        c = load_scene_config(args.scene).camera
        if c.full_well > 0:
            cam = {"full_well": float(c.full_well),
                   "read_noise": float(c.read_noise_e),
                   "adc_bits": int(c.bit_depth)}
            source = f"the [camera] of {args.scene}"
        elif all(getattr(args, k) is None for k in cam):
            raise InputError(f"--scene {args.scene}: its [camera] is ideal (full_well = 0); "
                             "give the camera with --full-well, --read-noise and --adc-bits")
    given = {k: getattr(args, k) for k in cam if getattr(args, k) is not None}
    if given:
        cam.update(given)
        source = ("the flags" if len(given) == 3 else
                  f"the flags ({', '.join(sorted(given))}) and {source}")
    return cam, source


def capture_projector(args):
    """(ProjectorModel, source): the flags', else the scene file's [projector], else
    :data:`catadioptric.features.budget.PROJECTOR` (8 bits, γ 2.2). The capture model takes
    the projector as linearised for its γ: a scene's ``true_gamma`` (a linearisation error,
    which stability's map (b) studies) is not designed for."""
    from catadioptric.features.budget import PROJECTOR
    from catadioptric.simulator.capture.camera import ProjectorModel
    proj, source = PROJECTOR, "defaults"
    if args.scene is not None:
        from catadioptric.pipeline.settings import load_scene_config
        proj, source = load_scene_config(args.scene).projector, f"the [projector] of {args.scene}"
    bits = proj.bits if args.projector_bits is None else args.projector_bits
    gamma = proj.gamma if args.projector_gamma is None else args.projector_gamma
    if (bits, gamma) != (proj.bits, proj.gamma):
        source = f"the flags and {source}"
    return ProjectorModel(gamma=gamma, bits=bits), source


__all__ = ["DEFAULT_CAMERA", "capture_camera", "capture_projector"]
