"""The shared pipeline under every command and study, in the order data flows:
the settings model (:mod:`.settings`: a scene file and its defaults, validated) and a user's
request built from it (:mod:`.request`); the rung that fits the object (:mod:`.rung`); the scene
ready to render (:mod:`.setup`); the renderer factory (:mod:`.renderers`); the illumination
series (:mod:`.series`); features and their optical check (:mod:`.optical_check`); their
evaluation (:mod:`.accuracy`); weights files (:mod:`.pattern_files`), the camera and projector
they are captured with (:mod:`.capture_settings`) and their use on an inspection line
(:mod:`.inspection`). Each computes and returns results; files and figures are written by
:mod:`catadioptric.output`."""
