"""A multi-class DRASiW classifier on the :mod:`jwnn.ram` core (scikit-learn style).

One discriminator per class, all sharing one n-tuple mapping: counters ``[C, N, 2**n]``.
Prediction bleaches (raises the counter threshold) until one class leads uniquely.
"""
from __future__ import annotations

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jwnn import atomic, ram
from jwnn.encode.codes import thermometer
from jwnn.mapping import make_mapping

FORMAT = "jwnn.drasiw-classifier"
VERSION = 1


@jax.jit
def _scores(counters, addr):
    """``[B, C]`` bleached responses and ``[B]`` levels for addresses ``[B, N]``."""
    def one(a):
        vals = jnp.take_along_axis(counters, jnp.broadcast_to(a[None, :, None], counters.shape[:2] + (1,)), axis=2)[..., 0]
        return ram.bleach(vals)  # vals [C, N]

    out = jax.vmap(one)(addr)
    return out.responses, out.level, out.confidence


class DRASiWClassifier:
    """DRASiW classifier with bleaching.

    Parameters
    ----------
    n: tuple size (address bits per RAM), 1..16.
    seed: seed of the n-tuple mapping.
    thermometer_levels: if given, inputs are real-valued features in ``[lo, hi]`` encoded with a
        thermometer code of this many levels per feature; otherwise inputs must be 0/1 arrays.
    lo, hi: the range of the features for the thermometer code.
    bleaching: if False, predict with the plain (``b = 0``) responses.
    dtype: counter dtype (``int32``, ``uint16`` or ``uint8``; counts saturate).
    batch_size: samples per compiled prediction batch (static shapes: the last batch is padded).
    """

    def __init__(self, n: int = 8, seed: int = 0, thermometer_levels: int | None = None,
                 lo: float = 0.0, hi: float = 1.0, bleaching: bool = True, dtype: str = "int32",
                 completion: str = "wrap", batch_size: int = 256):
        self.n, self.seed = n, seed
        self.thermometer_levels, self.lo, self.hi = thermometer_levels, lo, hi
        self.bleaching, self.dtype, self.completion, self.batch_size = bleaching, dtype, completion, batch_size
        self.classes_ = None
        self.counters_ = None
        self.mapping_ = None

    # -- encoding -------------------------------------------------------------------------
    def _encode(self, X) -> jax.Array:
        X = np.asarray(X)
        if X.ndim < 2:
            raise ValueError(f"X must be [samples, features...]; got shape {X.shape}")
        if len(X) == 0:
            raise ValueError("X has no samples")
        X = X.reshape(len(X), -1)
        if self.thermometer_levels:
            return thermometer(X, self.thermometer_levels, self.lo, self.hi).reshape(len(X), -1)
        if not np.isin(X, (0, 1)).all():
            raise ValueError("X must be 0/1 bits (or set thermometer_levels to encode real features)")
        return jnp.asarray(X.astype(np.uint8))

    def _check_fitted(self):
        if self.counters_ is None:
            raise RuntimeError("this DRASiWClassifier is not fitted yet; call fit first")

    # -- training -------------------------------------------------------------------------
    def fit(self, X, y):
        """Forget everything and train on ``X``, ``y``."""
        self.classes_ = None
        self.counters_ = None
        return self.partial_fit(X, y, classes=np.unique(np.asarray(y)))

    def partial_fit(self, X, y, classes=None):
        """Train on more samples (DRASiW counts accumulate). ``classes`` is needed on the first call."""
        bits = self._encode(X)
        y = np.asarray(y)
        if len(y) != bits.shape[0]:
            raise ValueError(f"X has {bits.shape[0]} samples but y has {len(y)} labels")
        if self.counters_ is None:
            if classes is None:
                raise ValueError("the first partial_fit needs classes=")
            self.classes_ = np.asarray(classes)
            self.mapping_ = make_mapping((bits.shape[1],), self.n, self.seed, self.completion)
            self.counters_ = ram.init_counters(self.mapping_, self.dtype, discriminators=len(self.classes_))
        elif bits.shape[1] != self.mapping_.size:
            raise ValueError(f"X encodes to {bits.shape[1]} bits; the classifier was fitted on {self.mapping_.size}")
        lookup = {c: i for i, c in enumerate(self.classes_.tolist())}
        try:
            labels = np.array([lookup[v] for v in y.tolist()], np.int32)
        except KeyError as e:
            raise ValueError(f"label {e.args[0]!r} is not one of the classes {self.classes_.tolist()}") from None
        addr = ram.batch_addresses(bits, self.mapping_)
        self.counters_ = ram.train_batch(self.counters_, addr, jnp.asarray(labels))
        return self

    # -- prediction -----------------------------------------------------------------------
    def decision_function(self, X) -> np.ndarray:
        """``[samples, classes]`` responses (bleached when ``bleaching``)."""
        self._check_fitted()
        bits = self._encode(X)
        if bits.shape[1] != self.mapping_.size:
            raise ValueError(f"X encodes to {bits.shape[1]} bits; the classifier was fitted on {self.mapping_.size}")
        addr = ram.batch_addresses(bits, self.mapping_)
        out = []
        bs = self.batch_size
        for i in range(0, addr.shape[0], bs):
            chunk = addr[i:i + bs]
            pad = bs - chunk.shape[0]
            if pad:
                chunk = jnp.concatenate([chunk, jnp.zeros((pad, chunk.shape[1]), chunk.dtype)])
            if self.bleaching:
                resp = _scores(self.counters_, chunk)[0]
            else:
                resp = jax.vmap(lambda a: ram.response(self.counters_, a))(chunk)
            out.append(np.asarray(resp)[: bs - pad])
        return np.concatenate(out)

    def predict(self, X) -> np.ndarray:
        return self.classes_[np.argmax(self.decision_function(X), axis=1)]

    def predict_proba(self, X) -> np.ndarray:
        """Responses normalised to sum to 1 per sample (uniform when every class answers 0)."""
        r = self.decision_function(X).astype(np.float64)
        tot = r.sum(1, keepdims=True)
        return np.where(tot > 0, r / np.where(tot > 0, tot, 1), 1.0 / r.shape[1])

    def score(self, X, y) -> float:
        return float(np.mean(self.predict(X) == np.asarray(y)))

    # -- persistence ----------------------------------------------------------------------
    def get_params(self) -> dict:
        return dict(n=self.n, seed=self.seed, thermometer_levels=self.thermometer_levels, lo=self.lo,
                    hi=self.hi, bleaching=self.bleaching, dtype=self.dtype, completion=self.completion,
                    batch_size=self.batch_size)

    def save(self, path) -> Path:
        """Write a versioned ``.npz`` (counters, classes, settings)."""
        self._check_fitted()
        path = Path(path)
        meta = dict(format=FORMAT, version=VERSION, params=self.get_params(), retina=self.mapping_.size)
        with atomic.replacing(path) as tmp, open(tmp, "wb") as f:
            np.savez(f, meta=np.array(json.dumps(meta)), counters=np.asarray(self.counters_),
                     classes=self.classes_)
        return path

    @classmethod
    def load(cls, path) -> "DRASiWClassifier":
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"no classifier file at {path}")
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            if meta.get("format") != FORMAT:
                raise ValueError(f"{path} is not a jwnn DRASiW classifier file")
            if meta.get("version") != VERSION:
                raise ValueError(f"{path} has format version {meta.get('version')}; this jwnn reads {VERSION}")
            clf = cls(**meta["params"])
            clf.classes_ = z["classes"]
            clf.counters_ = jnp.asarray(z["counters"])
        clf.mapping_ = make_mapping((meta["retina"],), clf.n, clf.seed, clf.completion)
        return clf
