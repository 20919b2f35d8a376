"""The follower's servo law of "Can you follow that guy?" (Staffa et al., ESANN 2014, section 3.1).

The paper's Pioneer robot takes a linear velocity ``v`` and an angular velocity ``omega``. After
every frame the WiSARD tracker names the discriminator with the best response, at ``(i, j)`` in the
prediction window relative to the central one, and the robot nudges its velocities::

    v'     = v     + j * eps     (j > 0: the leader moves away -> speed up; j < 0: it approaches -> slow down)
    omega' = omega - i * eps     (i > 0: the leader moved right -> turn right; i < 0: turn left)

Sign conventions chosen here (the paper writes only ``omega +- i * eps``):

- ``i`` is the horizontal displacement, positive to the RIGHT (image columns grow).
- ``j`` is the vertical displacement in the paper's ``y`` axis, positive UP in the image (a leader
  walking away from a forward-looking camera rises toward the horizon). In image rows (growing
  downwards) that is ``j = -dy``; :func:`shift_to_ij` does the conversion from the tracker's
  ``(dy, dx)`` shift.
- ``omega`` follows ROS REP-103 (z up): ``omega > 0`` turns LEFT (counter-clockwise), so a target
  to the right (``i > 0``) lowers ``omega``.

``eps`` is the gain: velocity change per unit of displacement (the paper's "small" increment).
With ``eps = 0`` the robot never moves (the paper's fixed camera, FC).
"""
from __future__ import annotations

import jax.numpy as jnp


def _check_eps(eps):
    if isinstance(eps, (int, float)) and not isinstance(eps, bool):
        if not eps >= 0:  # also catches NaN
            raise ValueError(f"servo: eps must be a finite number >= 0; got {eps!r}")
        if eps == float("inf"):
            raise ValueError(f"servo: eps must be finite; got {eps!r}")


def servo(shift_ij, v, omega, eps):
    """One step of the servo law: ``(i, j), v, omega -> (v + j * eps, omega - i * eps)``.

    shift_ij: ``[..., 2]`` best displacement ``(i, j)``: ``i`` right-positive, ``j`` up-positive
        (see the module docstring; :func:`shift_to_ij` converts the tracker's ``(dy, dx)``).
    v, omega: current linear and angular velocity (scalars or arrays broadcasting with
        ``shift_ij[..., 0]``).
    eps: gain >= 0.
    Returns ``(v', omega')`` as float32 arrays. Pure and jittable (and vmappable over a batch).
    """
    _check_eps(eps)
    s = jnp.asarray(shift_ij, jnp.float32)
    if s.ndim == 0 or s.shape[-1] != 2:
        raise ValueError(f"servo: shift_ij must be [..., 2] (i, j); got shape {tuple(s.shape)}")
    i, j = s[..., 0], s[..., 1]
    eps = jnp.asarray(eps, jnp.float32)
    v_new = jnp.asarray(v, jnp.float32) + j * eps
    omega_new = jnp.asarray(omega, jnp.float32) - i * eps
    return v_new, omega_new


def shift_to_ij(shift_yx):
    """The tracker's shift ``[..., 2]`` ``(dy, dx)`` (image rows down, columns right) -> ``(i, j) = (dx, -dy)``."""
    s = jnp.asarray(shift_yx, jnp.float32)
    if s.ndim == 0 or s.shape[-1] != 2:
        raise ValueError(f"shift_to_ij: shift must be [..., 2] (dy, dx); got shape {tuple(s.shape)}")
    return jnp.stack([s[..., 1], -s[..., 0]], axis=-1)


def window_velocity(v, omega):
    """``(v, omega)`` -> ``[..., 2]`` ``(vx, vy)``: how a virtual camera window moves over the frame, px/frame.

    Turning right (``omega < 0``) pans the window right (``vx = -omega``); driving forward
    (``v > 0``) toward a leader that rose in the image moves the window up (``vy = -v`` in rows).
    So a constant displacement ``d`` (in pixels) accelerates the window by ``eps * d`` toward it.
    """
    v = jnp.asarray(v, jnp.float32)
    omega = jnp.asarray(omega, jnp.float32)
    return jnp.stack(jnp.broadcast_arrays(-omega, -v), axis=-1)


__all__ = ["servo", "shift_to_ij", "window_velocity"]
