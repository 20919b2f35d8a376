"""Metrics (DESIGN.md, "Metrics"): hand-made cases and a property test against plain Python loops."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jwnn import metrics as M


# ----------------------------------------------------------------------------- plain references
def ref_iou(p, g):
    if not all(math.isfinite(v) for v in list(p) + list(g)):
        return math.nan
    pw, ph, gw, gh = max(p[2], 0), max(p[3], 0), max(g[2], 0), max(g[3], 0)
    ix = min(p[0] + pw, g[0] + gw) - max(p[0], g[0])
    iy = min(p[1] + ph, g[1] + gh) - max(p[1], g[1])
    inter = max(ix, 0) * max(iy, 0)
    union = pw * ph + gw * gh - inter
    return 0.0 if union <= 0 else min(max(inter / union, 0.0), 1.0)


def ref_ce(p, g):
    return math.hypot(p[0] + p[2] / 2 - g[0] - g[2] / 2, p[1] + p[3] / 2 - g[1] - g[3] / 2)


def ref_valid(g):
    return all(math.isfinite(v) for v in g) and g[2] > 0 and g[3] > 0


def ref_summary(pred, gt, R):
    T = len(gt)
    valid = [ref_valid(g) for g in gt]
    first = next(g for g, v in zip(gt, valid) if v)
    k = (first[2] + first[3]) / 4 + R
    ce = [ref_ce(p, g) for p, g in zip(pred, gt)]
    ov = [ref_iou(p, g) for p, g in zip(pred, gt)]
    n = sum(valid)
    counted, errs = 0, []
    for t in range(T):
        if not valid[t]:
            continue
        if not ce[t] <= k:
            break
        counted += 1
        errs.append(ce[t])
    prec = sum(1 for t in range(T) if valid[t] and ce[t] <= 20) / n
    succ = []
    for i in range(21):
        thr = i / 20
        succ.append(sum(1 for t in range(T) if valid[t] and ov[t] > thr) / n)
    return {
        "frames": n,
        "ce": sum(ce[t] for t in range(T) if valid[t]) / n,
        "sr": counted / n,
        "te_until_failure": sum(errs) / len(errs) if errs else math.nan,
        "precision20": prec,
        "auc": sum(succ) / 21,
    }


# ----------------------------------------------------------------------------- hand-made cases
def _moving_boxes(T=50, w=70.0, h=70.0):
    x = 100 + 3.0 * np.arange(T)
    y = 80 + 2.0 * np.arange(T)
    return np.stack([x, y, np.full(T, w), np.full(T, h)], axis=1)


def test_perfect_track():
    gt = _moving_boxes()
    s = M.summarize(gt, gt, np.ones(len(gt), bool), seconds=2.0)
    assert s["frames"] == 50
    assert s["ce"] == 0 and s["te"] == 0 and s["te_until_failure"] == 0
    assert s["sr"] == 1.0 and s["precision20"] == 1.0
    assert s["auc"] == pytest.approx(20 / 21)
    assert s["fps"] == pytest.approx(49 / 2.0)  # frames stepped after the first / seconds (jwnn.timing)


def test_sr_threshold_paper_value():
    assert M.sr_threshold([0, 0, 70, 70], 10) == 45.0
    with pytest.raises(ValueError, match="w > 0"):
        M.sr_threshold([0, 0, 0, 70], 10)


def test_track_failing_at_frame_k():
    gt = _moving_boxes(40)
    pred = gt.copy()
    pred[10:, 0] += 100.0  # far beyond k = 45 from frame 10 on
    pred[5, 0] += 10.0  # small error before the failure
    s = M.summarize(pred, gt)
    assert s["sr"] == pytest.approx(10 / 40)
    assert s["te_until_failure"] == pytest.approx(10.0 / 10)
    assert s["precision20"] == pytest.approx(10 / 40)
    # recovering later does not raise SR (first failure counts)
    pred[20:] = gt[20:]
    assert M.summarize(pred, gt)["sr"] == pytest.approx(10 / 40)
    assert M.summarize(pred, gt)["precision20"] == pytest.approx(30 / 40)


def test_error_exactly_k_is_not_failure():
    gt = _moving_boxes(5)
    pred = gt.copy()
    pred[2, 0] += 45.0
    assert M.summarize(pred, gt)["sr"] == 1.0
    pred[2, 0] += 1e-9
    assert M.summarize(pred, gt)["sr"] == pytest.approx(2 / 5)


def test_invalid_frames_ignored():
    gt = _moving_boxes(20)
    pred = gt.copy()
    pred[[3, 7]] += 500.0  # garbage on frames whose truth is invalid
    gt_bad = gt.copy()
    gt_bad[3] = np.nan
    gt_bad[7, 2] = 0.0
    s = M.summarize(pred, gt_bad)
    assert s["frames"] == 18
    assert s["sr"] == 1.0 and s["precision20"] == 1.0 and s["ce"] == 0
    assert s["auc"] == pytest.approx(20 / 21)
    # an explicit mask is combined with the validity rule
    mask = np.ones(20, bool)
    mask[0] = False
    s2 = M.summarize(pred, gt_bad, mask)
    assert s2["frames"] == 17


def test_nan_prediction_is_a_failure():
    gt = _moving_boxes(10)
    pred = gt.copy()
    pred[4] = np.nan
    s = M.summarize(pred, gt)
    assert s["sr"] == pytest.approx(4 / 10)
    assert s["precision20"] == pytest.approx(9 / 10)
    assert np.isnan(M.iou(pred, gt)[4])


def test_mi_centres_give_te():
    gt = _moving_boxes(10)
    mi = M.centre(gt) + np.array([3.0, 4.0])
    s = M.summarize(gt, gt, mi_centres=mi)
    assert s["te"] == pytest.approx(5.0) and s["te_until_failure"] == pytest.approx(5.0)
    assert s["ce"] == 0


def test_iou_basic():
    a = np.array([[0, 0, 10, 10]], float)
    assert M.iou(a, a)[0] == 1.0
    assert M.iou(a, a + [5, 0, 0, 0])[0] == pytest.approx(50 / 150)
    assert M.iou(a, a + [20, 0, 0, 0])[0] == 0.0
    assert M.iou([0, 0, 0, 0], [0, 0, 0, 0])[0] == 0.0


def test_curves():
    gt = _moving_boxes(10)
    t, p = M.precision_curve(np.zeros(10), np.ones(10, bool))
    assert t.shape == p.shape and np.all(p == 1)
    t, s = M.success_curve(np.ones(10), np.ones(10, bool))
    assert t.shape == (21,) and s[-1] == 0 and np.all(s[:-1] == 1)
    assert M.auc(M.iou(gt, gt), np.ones(10, bool)) == pytest.approx(20 / 21)


def test_summarize_phases():
    gt = _moving_boxes(30)
    pred = gt.copy()
    pred[15:20, 0] += 100  # fail in the middle of phase b, recover
    phases = [("a", 0, 10), ("b", 10, 20), ("c", 20, 30)]
    out = M.summarize_phases(pred, gt, None, phases, seconds=np.full(30, 0.01))
    assert list(out) == ["a", "b", "c"]
    assert out["a"]["sr"] == 1.0 and out["c"]["sr"] == 1.0
    assert out["b"]["sr"] == pytest.approx(0.5)
    assert out["b"]["frames"] == 10 and out["b"]["fps"] == pytest.approx(100.0)
    with pytest.raises(ValueError, match="do not fit"):
        M.summarize_phases(pred, gt, None, [("x", 20, 40)])


def test_shape_errors():
    gt = _moving_boxes(10)
    with pytest.raises(ValueError, match="pred_boxes has 9 frames but gt_boxes has 10"):
        M.summarize(gt[:9], gt)
    with pytest.raises(ValueError, match=r"\[T, 4\]"):
        M.centre_error(np.zeros((10, 3)), gt)
    with pytest.raises(ValueError, match="valid must be a mask"):
        M.summarize(gt, gt, np.ones(9, bool))
    with pytest.raises(ValueError, match="mi_centres"):
        M.summarize(gt, gt, mi_centres=np.zeros((10, 3)))
    with pytest.raises(ValueError, match="no frame has a valid"):
        M.summarize(gt, np.full((10, 4), np.nan))


def test_zero_valid_frames_is_nan():
    assert math.isnan(M.success_rate(np.zeros(3), np.zeros(3, bool), 10))
    assert math.isnan(M.precision_at(np.zeros(3), np.zeros(3, bool)))


# ----------------------------------------------------------------------------- property test
coord = st.floats(-50, 150, allow_nan=False, width=32)
size = st.floats(0.5, 80, allow_nan=False, width=32)
box = st.tuples(coord, coord, size, size)
maybe_bad = st.one_of(box, box, box, st.just((math.nan, 0.0, 10.0, 10.0)), st.just((0.0, 0.0, 0.0, 5.0)))


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(box, maybe_bad), min_size=1, max_size=25), st.integers(0, 20))
def test_summary_matches_loop_reference(pairs, R):
    pred = [p for p, _ in pairs]
    gt = [g for _, g in pairs]
    if not any(ref_valid(g) for g in gt):
        gt[0] = (1.0, 2.0, 3.0, 4.0)
    ref = ref_summary(pred, gt, R)
    got = M.summarize(np.array(pred), np.array(gt), radius=R)
    for key, val in ref.items():
        if isinstance(val, float) and math.isnan(val):
            assert math.isnan(got[key]), key
        else:
            assert got[key] == pytest.approx(val, rel=1e-9, abs=1e-9), key
    ov = M.iou(np.array(pred), np.array(gt))
    for t in range(len(gt)):
        r = ref_iou(pred[t], gt[t])
        assert (math.isnan(r) and math.isnan(ov[t])) or ov[t] == pytest.approx(r, abs=1e-12)
