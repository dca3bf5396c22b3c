"""The device's own checks: ``validate-geometry`` traces the mirror, the lens and the
projector against their closed forms (:mod:`.checks`) and draws them (:mod:`.figures`)."""
