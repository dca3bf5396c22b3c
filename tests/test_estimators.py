"""scikit-learn's own estimator checks (``check_estimator``) on every feature extractor in
``features/``: the API the project promises (fit returns self, n_features_in_ checked in
transform, clone, pickling, read-only input, …) as scikit-learn itself tests it. Checks
that cannot apply are skipped by scikit-learn's own tags, each stated where it is set:
the supervised extractors require y (``target_tags.required``), NMF takes non-negative input
only (``input_tags.positive_only``), and scikit-learn adapts its data to them."""
import warnings

import pytest
from sklearn.utils.estimator_checks import check_estimator

from catadioptric.features import FDA, NMF, PCA
from catadioptric.features.design import NoiseAwareFDA, PatternDesign
from catadioptric.features.selection import ForwardSelection


@pytest.mark.parametrize("estimator", [PCA(), FDA(), NMF(), NoiseAwareFDA(), PatternDesign(),
                                       ForwardSelection()], ids=lambda e: type(e).__name__)
def test_scikit_learn_estimator_checks_pass(estimator):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        results = check_estimator(estimator, on_fail=None)
    failed = [(r["check_name"], str(r["exception"])[:200]) for r in results
              if r["status"] == "failed"]
    assert len(results) >= 40 and not failed, failed
