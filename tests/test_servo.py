"""The follower's servo law: hand-made cases for every direction, a numpy reference (hypothesis),
jit/vmap, the shift conversion and the window velocity, bad input."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from jwnn.track.servo import servo, shift_to_ij, window_velocity


def ref_servo(i, j, v, omega, eps):
    """The paper's law with this module's signs: v += j*eps (j up = away), omega -= i*eps (i right)."""
    return v + j * eps, omega - i * eps


@pytest.mark.parametrize(
    "ij, expect",
    [
        ((0, 0), (1.0, 0.5)),  # best window is the central one: nothing changes
        ((0, 2), (1.2, 0.5)),  # leader moving away (up): speed up by j*eps
        ((0, -3), (0.7, 0.5)),  # leader approaching (down): slow down
        ((4, 0), (1.0, 0.1)),  # leader to the right: turn right (omega down, ROS: + is left)
        ((-1, 0), (1.0, 0.6)),  # leader to the left: turn left
        ((2, -1), (0.9, 0.3)),  # both at once
    ],
)
def test_hand_made_cases(ij, expect):
    v, omega = servo(ij, 1.0, 0.5, 0.1)
    np.testing.assert_allclose([float(v), float(omega)], expect, atol=1e-6)


def test_zero_gain_is_a_fixed_camera():
    v, omega = servo((7, -5), 0.25, -0.75, 0.0)
    assert float(v) == 0.25 and float(omega) == -0.75


@settings(max_examples=60, deadline=None)
@given(
    st.integers(-10, 10), st.integers(-10, 10),
    st.floats(-50, 50, width=32), st.floats(-50, 50, width=32), st.floats(0, 2, width=32),
)
def test_matches_numpy_reference(i, j, v, omega, eps):
    got = servo(np.array([i, j]), v, omega, eps)
    want = ref_servo(np.float32(i), np.float32(j), np.float32(v), np.float32(omega), np.float32(eps))
    np.testing.assert_allclose([float(got[0]), float(got[1])], [float(want[0]), float(want[1])], rtol=1e-6, atol=1e-5)


def test_jit_and_vmap_over_a_batch():
    rng = np.random.default_rng(0)
    ij = rng.integers(-10, 11, size=(7, 2)).astype(np.float32)
    v = rng.normal(size=7).astype(np.float32)
    om = rng.normal(size=7).astype(np.float32)
    f = jax.jit(jax.vmap(lambda s, a, b: servo(s, a, b, 0.3)))
    gv, go = f(ij, v, om)
    wv, wo = ref_servo(ij[:, 0], ij[:, 1], v, om, np.float32(0.3))
    np.testing.assert_allclose(gv, wv, rtol=1e-6)
    np.testing.assert_allclose(go, wo, rtol=1e-6)
    # broadcasting without vmap gives the same
    bv, bo = servo(ij, v, om, 0.3)
    np.testing.assert_allclose(bv, wv, rtol=1e-6)
    np.testing.assert_allclose(bo, wo, rtol=1e-6)


def test_shift_conversion_and_window_velocity_close_the_loop():
    # the tracker saw the target move 3 rows down and 2 columns right: (dy, dx) = (3, 2)
    ij = shift_to_ij(jnp.array([3.0, 2.0]))
    np.testing.assert_array_equal(np.asarray(ij), [2.0, -3.0])  # i = right, j = up
    v, omega = servo(ij, 0.0, 0.0, 0.5)
    vel = np.asarray(window_velocity(v, omega))  # (vx, vy) of the camera window, px/frame
    np.testing.assert_allclose(vel, [1.0, 1.5])  # the window moves toward the target: eps * (dx, dy)
    # a batch
    np.testing.assert_array_equal(np.asarray(shift_to_ij(np.array([[1, 0], [0, 1]]))), [[0, -1], [1, 0]])


def test_integrating_displacements_is_proportional_pointing():
    # sum of the law over frames: the window speed equals eps times the accumulated displacement
    rng = np.random.default_rng(1)
    v = omega = 0.0
    total = np.zeros(2)
    for _ in range(20):
        d = rng.integers(-3, 4, size=2).astype(np.float32)  # (dy, dx)
        v, omega = servo(shift_to_ij(d), v, omega, 0.25)
        total += d[::-1]
    np.testing.assert_allclose(np.asarray(window_velocity(v, omega)), 0.25 * total, atol=1e-5)


@pytest.mark.parametrize("eps, msg", [(-0.1, "eps must be"), (float("nan"), "eps must be"), (float("inf"), "finite")])
def test_bad_gain(eps, msg):
    with pytest.raises(ValueError, match=msg):
        servo((1, 1), 0.0, 0.0, eps)


@pytest.mark.parametrize("shift", [3.0, (1, 2, 3), np.zeros((4, 3))])
def test_bad_shift(shift):
    with pytest.raises(ValueError, match=r"\[\.\.\., 2\]"):
        servo(shift, 0.0, 0.0, 0.1)
    with pytest.raises(ValueError, match=r"\[\.\.\., 2\]"):
        shift_to_ij(shift)
