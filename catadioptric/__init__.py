"""The application layer: the ``catadioptric`` command line, which alone sees both
:mod:`simulator` and :mod:`features`."""
