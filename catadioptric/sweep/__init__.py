"""Design-space sweeps (``catadioptric sweep``) on Ray: grid, random or Bayesian (Optuna)
search over any key of the scene file, with named objectives.

A sweep file (TOML)::

    [sweep]
    name = "device design"
    search = "grid"            # grid | random | bayes
    samples = 16               # random / bayes: number of points
    seed = 0
    scene = "scene.toml"       # optional base scene file (relative to the sweep file)
    objectives = ["field_homogeneity", "crosstalk_outer_ring", "power_on_object"]
    optimise = "crosstalk_outer_ring"   # bayes: the objective to …
    direction = "minimize"               # … minimize or maximize (default: the objective's own)
    cpus_per_point = 1
    gpus_per_point = 0         # 1 on GPU nodes: one point per GPU (Ray sets CUDA_VISIBLE_DEVICES)

    [grid]                     # search = grid: lists of values per key
    "optics.mirror_alpha" = [0.1, 0.2, 0.3]
    "device.focal_length_mm" = [35.0, 50.0, 75.0]

    [space]                    # random / bayes: {low, high, log} ranges or lists of choices
    "optics.mirror_alpha" = { low = 0.05, high = 0.5, log = true }

    [fixed]                    # applied to every point
    "camera.resolution" = 48

    [objective_settings]       # see OBJECTIVES
    radius_mm = 10.0
    spp = 64

Every point is a pure function of its configuration (the scene configuration after the
point's keys, the objectives and their settings): it is cached under a content hash of that
and the package version in ``DIR/points/<hash>.json``, written by the worker that computed
it (atomically), so a driver killed with SIGKILL loses no finished point and a rerun computes
only the missing ones. A point whose configuration is invalid is recorded as failed with its
error, and the sweep goes on; a point whose worker dies is retried by Ray (twice).

Execution: an embedded local Ray cluster sized to the machine's cores (``ray.init``:
nothing to start by hand, nothing left running after it), or an existing cluster
(``--address auto`` or ``HOST:PORT``: start one with ``ray start --head`` on one node and
``ray start --address=HEAD:6379`` on the others): a lost worker node's points are rerun on
the others; a lost head stops the sweep with a one-line error (exit code 2), the finished
points cached for the rerun. Each task sets Dr.Jit's thread count to its CPU share and uses
its own kernel-cache directory. Results: ``DIR/results.csv`` (one row
per point: configuration columns, objectives, seconds, status) and ``DIR/results.json``;
charts: Pareto fronts and one-parameter slices with error bars.

Modules: :mod:`.spec` (the sweep file and its points), :mod:`.objectives` (what a point
computes, the objectives' directions, the Pareto front), :mod:`.engine` (one point, cached;
the sweep on Ray or serially), :mod:`.reaper` (the embedded cluster's reaper script),
:mod:`.results` and :mod:`.charts`. What is imported here is light (NumPy and the standard
library): Ray, Optuna and the renderer load when a sweep runs.
"""
from .engine import ClusterLost, evaluate_point, run_sweep
from .results import write_results
from .spec import load_sweep

__all__ = ["ClusterLost", "evaluate_point", "load_sweep", "run_sweep", "write_results"]
