"""The demo and its report: ``demo`` renders the default study (series, features, their
optical check, a design through the device: :mod:`.study`), ``report`` adds the studies that
chart accuracy against images and budget (:mod:`.studies`) and writes an HTML page
(:mod:`.report_html`)."""
