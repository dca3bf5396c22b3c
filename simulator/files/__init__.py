"""Files: atomic writes and JSON (:mod:`.io`), illumination series as multi-channel EXR
(:mod:`.exr`), resumable series on disk (:mod:`.series`) and plain Mitsuba XML
(:mod:`.export`)."""
