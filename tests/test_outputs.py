"""Outputs on request: a step built for fewer outputs computes the same box, state and always-present
fields as one built for all of them, and None for what it was not asked for."""
import jax
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from jwnn.track import TrackerConfig, build
from jwnn.track.tracker import ALL_OUTPUTS, BOX_ONLY, EVAL_OUTPUTS, OPTIONAL_OUTPUTS, StepOutput, as_outputs
from helpers import SMALL, blob_clip

ALWAYS = [f for f in StepOutput._fields if f not in OPTIONAL_OUTPUTS]
CONFIGS = {
    "paper": TrackerConfig.paper(**SMALL),
    "default": TrackerConfig(radius=3, max_cells=10),
    "refit_recover": TrackerConfig(radius=3, max_cells=10, box_refit=0.5, centre="robust"),
}


def run(cfg, outputs, clip):
    trk = build(cfg, cfg.retina_for(clip.first_box[2:]), outputs)
    state = trk.init(clip.frame(0), clip.first_box)
    outs = [trk.output(state)]
    for i in range(1, len(clip)):
        state, o = trk.step(state, clip.frame(i))
        outs.append(o)
    return jax.device_get(state), jax.device_get(outs)


def same(a, b):
    return all(np.array_equal(x, y) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["paper", "refit_recover"])  # refit_recover: the default's stages and two more
def test_box_only_and_eval_outputs_equal_the_full_step(name):
    clip = blob_clip(T=8, seed=4)
    cfg = CONFIGS[name]
    s_all, o_all = run(cfg, None, clip)
    for want in (BOX_ONLY, EVAL_OUTPUTS):
        s, o = run(cfg, want, clip)
        assert same(s, s_all)  # the state (memory, box, filter) does not depend on what is reported
        for a, b in zip(o, o_all):
            for f in StepOutput._fields:
                if f in ALWAYS or f in want:
                    assert np.array_equal(getattr(a, f), getattr(b, f)), f
                else:
                    assert getattr(a, f) is None, f


@pytest.mark.slow
@settings(max_examples=2, deadline=None)  # each set of outputs compiles the default's step (~8 s)
@given(st.sets(st.sampled_from(OPTIONAL_OUTPUTS)))
def test_any_subset_of_outputs_reports_the_full_values(want):
    clip = blob_clip(T=4, seed=1)
    cfg = CONFIGS["default"]
    _, o_all = run(cfg, None, clip)
    _, o = run(cfg, want, clip)
    for a, b in zip(o, o_all):
        for f in StepOutput._fields:
            if f in ALWAYS or f in want:
                assert np.array_equal(getattr(a, f), getattr(b, f)), f
            else:
                assert getattr(a, f) is None


def test_outputs_are_checked():
    assert as_outputs(None) == ALL_OUTPUTS and as_outputs("mask") == {"mask"}
    with pytest.raises(ValueError, match="unknown step outputs"):
        as_outputs(["box", "mental"])


@pytest.mark.slow
def test_summarize_scores_a_track_without_the_centres():
    """A box-only track is scored (AUC, SR, precision); the TE of a centre it did not compute is NaN,
    not an error and not the box centre's."""
    from jwnn.track import summarize, track

    clip = blob_clip(T=8, seed=4)
    cfg = CONFIGS["default"]
    result = track(clip, cfg, progress=False)  # the outputs of a build for fewer are the same (above)
    full = summarize(result, clip)
    for want, te, robust in ((BOX_ONLY, False, False), (("mi_centre",), True, False),
                             (("mi_centre_robust",), False, True)):
        kept = result.outputs._replace(**{f: None for f in OPTIONAL_OUTPUTS if f not in want})
        m = summarize(result._replace(outputs=kept), clip)
        for k in ("auc", "sr", "precision20", "ce"):
            assert m[k] == full[k], (want, k)
        assert (m["te"] == full["te"] and m["te_until_failure"] == full["te_until_failure"]) if te else \
            (np.isnan(m["te"]) and np.isnan(m["te_until_failure"])), want
        assert m["te_robust"] == full["te_robust"] if robust else np.isnan(m["te_robust"]), want
