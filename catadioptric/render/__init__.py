"""The scene commands: ``render`` (illumination series and captures of patterns), ``info``
(a scene or an image file described), ``export`` (a scene as Mitsuba XML) and ``mitsuba``
(Mitsuba's own command line on this project's plugins)."""
