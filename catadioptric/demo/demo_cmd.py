"""``catadioptric demo``: the demo's study (:mod:`catadioptric.demo.study`) on a scene file
and the command line's sample counts, after the request's size check."""
from __future__ import annotations


def cmd_demo(args) -> int:
    from catadioptric.demo.study import run_demo
    from catadioptric.output.paths import check_output_dir
    from catadioptric.pipeline.request import check_request, configure
    from catadioptric.pipeline.rung import resolve_rung
    from catadioptric.pipeline.series import DemoSettings
    check_output_dir(args.out, what="--out")
    cfg = configure(args.scene, res=args.res, delta=args.delta, rung=args.rung,
                    patterns=f"basis:{args.m}" if args.m else "")
    flags = dict(spp=args.spp, series_spp=args.series_spp, optical_spp=args.optical_spp)
    settings = DemoSettings.from_scene(cfg, seed=args.seed, **flags)
    sources = DemoSettings.sources(cfg, **flags)
    check_request(cfg, images=cfg.basis.m, spp=settings.series_spp, one_pass=True,
                  force=args.force, quiet=args.quiet)
    cfg, rung_choice = resolve_rung(cfg, quiet=args.quiet)
    run_demo(args.out, cfg, settings, quiet=args.quiet, sources=sources,
             rung_choice=rung_choice)
    return 0
