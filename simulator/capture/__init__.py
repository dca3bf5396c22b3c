"""Capture: the camera and projector models applied to rendered radiance (:mod:`.camera`)
and captures at a fixed photon budget (:mod:`.budget`)."""
