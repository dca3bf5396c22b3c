"""Where each method fails: stability maps at a fixed photon budget (``catadioptric
stability``). Each map is a function that computes and returns its results with a
*boundary* — the parameter value where a method stops beating uniform light, loses more
than one point of its best accuracy, or where optical ≠ image-space beyond noise:

a. :func:`.camera.map_camera` — camera noise (read noise × full well) at a fixed budget: score SNR
   and accuracy, optical (noisy ± captures) against image-space (noisy basis captures, then
   G·w): the multiplexing gain, against the prediction of :mod:`catadioptric.simulator.capture.budget`;
b. :func:`.projector.map_projector` — projector bit depth and a gamma mismatch: optical-score error and
   accuracy;
c. :func:`.device.map_device` — object size and displacement from F on the device rung for three f
   and three α: distant-learned patterns through the device, and device-learned ones; the
   rung error that ``render --rung auto`` uses;
d. :func:`.fda.map_fda` — FDA conditioning: training pixels per class, near-duplicate channels,
   shrinkage γ and Ledoit–Wolf: accuracy and the stability of the loadings; why FDA with
   two images can fall below uniform light;
e. :func:`.camera.map_cancellation` — per ± pattern, the predicted noise gain of s⁺L⁺ − s⁻L⁻
   against the measured score SNR;
f. :func:`.basis.map_basis` — basis design (m, δ): band coverage, the truncation error of smooth
   patterns and the accuracy of each method against coverage;
g. :func:`.fda.map_clustering` — k-means restarts and seeds, unequal class sizes.

Camera noise is applied to rendered capture images: the scene is rendered once (two seeds,
whose difference gives the render noise, stated and checked against the camera noise), then
≥ 20 independent camera-noise draws give the error bars. Accuracy everywhere is k-means
(k = classes) on a fixed stratified half of the scored pixels, evaluated on the other half.

Modules: :mod:`catadioptric.pipeline.settings` (the grids, validated; light to import), :mod:`.rendered` (the scene
rendered once and the shared statistics), one module per map (:mod:`.camera`,
:mod:`.projector`, :mod:`.device`, :mod:`.fda`, :mod:`.basis`), :mod:`.runner`
(:func:`.runner.run_stability`: every requested map) and :mod:`catadioptric.output.figures` (their charts).
Nothing is imported here, so reading the settings does not load the renderer.
"""
