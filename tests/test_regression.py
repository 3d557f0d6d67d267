"""CM-k-NN, k0-kc-NN and CM-LWR against direct transcriptions of the paper's equations."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from planners.database import load
from planners.online import DEFAULT_DB
from planners.regression import CMLWR, CMkNN, K0KcNN, make_predictor

DB_SMALL = DEFAULT_DB.with_name("db_20x5.npz")


@pytest.fixture(scope="module")
def db():
    return load(DB_SMALL)


def _sims(db, q0, qc):
    s1 = np.array([np.linalg.norm(x - q0) ** -2 for x in db.q0])  # Eq. (42), 2-norm
    s2 = np.array([np.linalg.norm(x - qc) ** -2 for x in db.qc])
    return s1, s2


def direct_k0kc(db, q0, qc, k0, kc):
    """Eq. (44) (and Eq. 35-36 with k0 = kc = k), loop by loop."""
    s1, s2 = _sims(db, q0, qc)
    i1 = np.argsort(-s1)[:k0]
    i2 = np.argsort(-s2)[:kc]
    c, wsum = np.zeros(7), 0.0
    for i in i1:
        for j in i2:
            w = s1[i] / (2 * kc * s1[i1].sum()) + s2[j] / (2 * k0 * s2[i2].sum())
            c += w * db.params[i, j]
            wsum += w
    return c, wsum


def direct_lwr(db, q0, qc, lam):
    """Eq. (38)-(40), loop by loop."""
    s1, s2 = _sims(db, q0, qc)
    c, big_w = np.zeros(7), 0.0
    for i in range(len(s1)):
        for j in range(len(s2)):
            w = np.exp(-(1 / s1[i] + 1 / s2[j]) / (2 * lam**2))
            c += w * db.params[i, j]
            big_w += w
    return c / big_w


def _inputs(db, rng, n=10):
    q0 = db.q0[rng.integers(0, db.shape[0], n)] + rng.normal(0, 0.1, (n, 3))
    qc = db.qc[rng.integers(0, db.shape[1], n)] + rng.normal(0, 0.1, (n, 3))
    return q0, qc


@pytest.mark.parametrize("k", [1, 2, 4, 5])
def test_knn_equals_transcription(db, rng, k):
    pred = CMkNN(k).fit(db)
    q0, qc = _inputs(db, rng)
    batch = pred.predict(q0, qc)
    for n in range(len(q0)):
        ref, wsum = direct_k0kc(db, q0[n], qc[n], k, k)
        assert wsum == pytest.approx(1.0, abs=1e-12)  # Eq. (37)
        np.testing.assert_allclose(pred.predict(q0[n], qc[n]), ref, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(batch[n], ref, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(("k0", "kc"), [(1, 5), (7, 3), (20, 2)])
def test_k0kc_equals_transcription(db, rng, k0, kc):
    pred = K0KcNN(k0, kc).fit(db)
    q0, qc = _inputs(db, rng)
    batch = pred.predict(q0, qc)
    for n in range(len(q0)):
        ref, wsum = direct_k0kc(db, q0[n], qc[n], k0, kc)
        assert wsum == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(pred.predict(q0[n], qc[n]), ref, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(batch[n], ref, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("lam", [0.2, 0.5, 1.5])
def test_lwr_equals_transcription(db, rng, lam):
    pred = CMLWR(lam).fit(db)
    q0, qc = _inputs(db, rng)
    batch = pred.predict(q0, qc)
    for n in range(len(q0)):
        ref = direct_lwr(db, q0[n], qc[n], lam)
        np.testing.assert_allclose(pred.predict(q0[n], qc[n]), ref, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(batch[n], ref, rtol=1e-10, atol=1e-12)


def test_weights_sum_to_one(db, rng):
    ones = dataclasses.replace(db, params=np.ones_like(db.params))
    q0, qc = _inputs(db, rng)
    for pred in (CMkNN(3), K0KcNN(6, 2), CMLWR(0.5), CMLWR(0.05)):
        np.testing.assert_allclose(pred.fit(ones).predict(q0, qc), 1.0, rtol=1e-12)
        np.testing.assert_allclose(pred.predict(q0[0], qc[0]), 1.0, rtol=1e-12)


def test_exact_hit_returns_that_entry(db):
    for pred in (CMkNN(4), K0KcNN(3, 2), CMLWR(0.5)):
        pred.fit(db)
        np.testing.assert_array_equal(pred.predict(db.q0[7], db.qc[3]), db.params[7, 3])
        out = pred.predict(db.q0[[7, 2]], db.qc[[3, 1]])
        np.testing.assert_array_equal(out, db.params[[7, 2], [3, 1]])


def test_half_hit_is_the_limit_of_the_formula(db, rng):
    """q0 equal to a database q0 (infinite Sim1): the prediction is the limit of nearby inputs."""
    qc = db.qc[2] + np.array([0.05, -0.03, 0.02])
    pred = CMkNN(3).fit(db)
    at = pred.predict(db.q0[4], qc)
    near = pred.predict(db.q0[4] + 1e-9, qc)
    np.testing.assert_allclose(at, near, rtol=1e-6, atol=1e-8)


def test_k0_kc_at_full_size_uses_all_data(db, rng):
    n0, nc = db.shape
    pred = K0KcNN(n0, nc).fit(db)
    q0, qc = db.q0[0] + 0.1, db.qc[0] + 0.1
    ref, _ = direct_k0kc(db, q0, qc, n0, nc)
    base = pred.predict(q0, qc)
    np.testing.assert_allclose(base, ref, rtol=1e-12)
    # every entry has a non-zero weight: perturbing the farthest one moves the prediction
    d = ((db.q0 - q0) ** 2).sum(1)[:, None] + ((db.qc - qc) ** 2).sum(1)[None, :]
    i, j = np.unravel_index(np.argmax(d), d.shape)
    params = db.params.copy()
    params[i, j] += 1.0
    moved = K0KcNN(n0, nc).fit(dataclasses.replace(db, params=params)).predict(q0, qc)
    assert np.all(moved > base)
    # and 6-NN on this database would ignore that entry
    assert np.allclose(
        CMkNN(3).fit(dataclasses.replace(db, params=params)).predict(q0, qc), CMkNN(3).fit(db).predict(q0, qc)
    )


@pytest.mark.parametrize(
    ("factory", "match"),
    [
        (lambda: CMkNN(0), r"k must be an integer in \[1, 5\]"),
        (lambda: CMkNN(6), r"k must be an integer in \[1, 5\]"),
        (lambda: K0KcNN(21, 2), r"k0 must be an integer in \[1, 20\]"),
        (lambda: K0KcNN(2, 6), r"kc must be an integer in \[1, 5\]"),
    ],
)
def test_bad_hyperparameters(db, factory, match):
    with pytest.raises(ValueError, match=match):
        factory().fit(db)


def test_bad_lambda_and_method():
    with pytest.raises(ValueError, match=r"lam must be in \(0, inf\)"):
        CMLWR(0.0)
    with pytest.raises(ValueError, match="lam must be"):
        CMLWR(float("nan"))
    with pytest.raises(ValueError, match="method must be one of"):
        make_predictor("svm")
    with pytest.raises(ValueError, match="needs both k0 and kc"):
        make_predictor("k0kc", k0=3)
    with pytest.raises(ValueError, match="call fit"):
        CMkNN(3).predict([0, 0, -1], [0, 0, -1])


def test_invalid_entries_carry_no_weight(db):
    status = db.status.copy()
    status[3, 2] = 1  # as if this pair had no verified optimum
    params = db.params.copy()
    params[3, 2] = np.nan
    broken = dataclasses.replace(db, status=status, params=params)
    q0, qc = db.q0[3] + 1e-3, db.qc[2] + 1e-3
    one = CMkNN(1).fit(broken)
    assert np.all(np.isnan(one.predict(q0, qc)))  # the only neighbour is invalid: no prediction
    assert np.all(np.isnan(one.predict(q0[None], qc[None])))
    two = CMkNN(2).fit(broken).predict(q0, qc)
    assert np.all(np.isfinite(two))
    np.testing.assert_allclose(CMkNN(2).fit(broken).predict(q0[None], qc[None])[0], two, rtol=1e-12)
    np.testing.assert_allclose(
        CMLWR(0.5).fit(broken).predict(q0, qc), CMLWR(0.5).fit(broken).predict(q0[None], qc[None])[0], rtol=1e-12
    )
