"""The device itself: ``validate-geometry`` traces the mirror, the lens and the projector
against their closed forms (:mod:`.checks`) and draws them (:mod:`.figures`); the real
device's side: ``export-patterns`` writes a weights file's captures as projector images
(:mod:`.export_cmd`), ``import`` reads captured basis images into a series
(:mod:`.import_cmd`), ``compare`` sets it beside the simulation (:mod:`.compare_cmd`)."""
