"""The feature commands: ``fit`` (FDA, PCA, NMF or forward selection learned from a basis
series, written as pattern weights) and ``score`` (rendered patterns turned into feature
images and scored)."""
