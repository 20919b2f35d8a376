"""The multi-class DRASiW classifier: real data (digits), persistence, partial fits, errors."""
import numpy as np
import pytest
from sklearn.datasets import load_digits
from sklearn.model_selection import train_test_split

from jwnn.classify import DRASiWClassifier


@pytest.fixture(scope="module")
def digits():
    return load_digits(return_X_y=True)


@pytest.mark.slow
def test_digits_accuracy_over_five_seeds(digits):
    X, y = digits
    accs = []
    for seed in range(5):
        Xtr, Xte, ytr, yte = train_test_split(X, y, test_size=0.3, random_state=seed, stratify=y)
        clf = DRASiWClassifier(n=8, seed=seed, thermometer_levels=8, lo=0, hi=16).fit(Xtr, ytr)
        accs.append(clf.score(Xte, yte))
    assert np.mean(accs) >= 0.90, accs  # measured: 0.964


def test_save_load_reproduces_predictions(digits, tmp_path):
    X, y = digits
    clf = DRASiWClassifier(n=6, seed=3, thermometer_levels=4, lo=0, hi=16).fit(X[:600], y[:600])
    path = clf.save(tmp_path / "clf.npz")
    back = DRASiWClassifier.load(path)
    assert np.array_equal(back.decision_function(X[600:800]), clf.decision_function(X[600:800]))
    assert np.array_equal(back.predict(X[600:800]), clf.predict(X[600:800]))
    assert back.get_params() == clf.get_params()


def test_partial_fit_equals_fit_and_proba(digits):
    X, y = digits
    kw = dict(n=6, seed=1, thermometer_levels=4, lo=0, hi=16)
    a = DRASiWClassifier(**kw).fit(X[:400], y[:400])
    b = DRASiWClassifier(**kw).partial_fit(X[:200], y[:200], classes=np.unique(y)).partial_fit(X[200:400], y[200:400])
    assert np.array_equal(np.asarray(a.counters_), np.asarray(b.counters_))
    p = a.predict_proba(X[400:450])
    assert p.shape == (50, 10) and np.allclose(p.sum(1), 1)


def test_bleaching_beats_plain_responses_on_saturated_memories(digits):
    X, y = digits
    Xtr, Xte, ytr, yte = train_test_split(X, y, test_size=0.3, random_state=0, stratify=y)
    kw = dict(n=4, seed=0, thermometer_levels=8, lo=0, hi=16)  # small tuples saturate: many ties
    plain = DRASiWClassifier(**kw, bleaching=False).fit(Xtr, ytr).score(Xte, yte)
    bleached = DRASiWClassifier(**kw).fit(Xtr, ytr).score(Xte, yte)
    assert bleached > plain


def test_classifier_errors(tmp_path):
    clf = DRASiWClassifier(n=2)
    with pytest.raises(RuntimeError, match="not fitted"):
        clf.predict(np.zeros((1, 4)))
    with pytest.raises(ValueError, match="0/1 bits"):
        clf.fit(np.full((2, 4), 0.5), [0, 1])
    with pytest.raises(ValueError, match="samples"):
        clf.fit(np.zeros((3, 4)), [0, 1])
    clf.fit(np.array([[0, 1, 1, 0], [1, 0, 0, 1]]), [0, 1])
    with pytest.raises(ValueError, match="encodes to 6 bits"):
        clf.predict(np.zeros((1, 6)))
    with pytest.raises(ValueError, match="not one of the classes"):
        clf.partial_fit(np.zeros((1, 4)), [7])
    with pytest.raises(FileNotFoundError):
        DRASiWClassifier.load(tmp_path / "missing.npz")
    bad = tmp_path / "bad.npz"
    np.savez(bad, meta=np.array('{"format": "other"}'))
    with pytest.raises(ValueError, match="not a jwnn"):
        DRASiWClassifier.load(bad)
