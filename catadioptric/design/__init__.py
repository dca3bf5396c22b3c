"""Patterns designed for a photon budget and applied as an inspection line would: ``design``
(captures designed from a basis series, with their optical check) and ``inspect`` (a weights
file's captures classified with its recorded classifier)."""
