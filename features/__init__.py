"""catadioptric.features: linear features of illumination series, encoded as patterns.

Builds on :mod:`simulator` (never the reverse): :mod:`.linear` holds FDA and PCA as
scikit-learn transformers whose loadings W (m × l) become ± pattern pairs; :mod:`.optical`
renders those pairs and compares optical with image-space scores; :mod:`.evaluation` does
k-means classification and cross-validation.
"""
from .linear import FDA, NMF, PCA

__all__ = ["FDA", "NMF", "PCA"]
