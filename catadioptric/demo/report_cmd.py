"""``catadioptric report``: the report (:mod:`catadioptric.demo.report`) on the demo in
``--out``, with the output folder and the scene file checked before the heavy imports."""
from __future__ import annotations


def cmd_report(args) -> int:
    from catadioptric.pipeline.settings import load_scene_config
    from catadioptric.output.paths import check_output_dir
    check_output_dir(args.out, what="--out")
    if args.scene is not None:
        load_scene_config(args.scene)  # a bad scene file before the heavy imports
    from catadioptric.pipeline.comparison import comparison_files
    comparison_files(args.compare)
    from catadioptric.demo.report import run_report
    from catadioptric.demo.studies import ReportConfig
    run_report(args.out, scene=args.scene, cfg=ReportConfig(
        pca_max=args.pca_max, nmf_max=args.nmf_max, fs_max=args.fs_max),
        stability=args.stability, sweeps=args.sweeps, quiet=args.quiet,
        rerun_demo=args.rerun_demo, compare=tuple(args.compare))
    return 0
