"""Joints between two markers, each with its own coordinates (relative motion).

A joint places its child marker frame relative to its parent marker frame:
``r_child = r_parent + A_parent t(q)`` and ``A_child = A_parent R(q)``, with q the joint's
coordinates and axes given in the parent marker frame. The coordinates are either free
(generalized coordinates, with an optional spring, damper and actuator) or prescribed by a
`driver`: a JAX function of time returning q(t), whose velocity and acceleration come from
autodiff.

:class:`Joint` holds the wiring; its `motion` (an :class:`AbstractMotion`) the kinematics.
The constructors :func:`Revolute`, :func:`Prismatic`, :func:`Cylindrical`,
:func:`Universal`, :func:`Spherical`, :func:`Free` and :func:`Fixed` build both.
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._math import axis_angle, rotvec


def _unit(axis, who):
    a = np.asarray(axis, dtype=float).reshape(3)
    n = np.linalg.norm(a)
    if not np.isfinite(n) or n == 0.0:
        raise ValueError(f"{who}: axis must be a non-zero 3-vector, got {axis!r}")
    return jnp.asarray(a / n)


class AbstractMotion(eqx.Module):
    """Relative kinematics of a joint with `n_coords` coordinates."""

    n_coords: eqx.AbstractClassVar[int]
    kind: eqx.AbstractClassVar[str]

    @abc.abstractmethod
    def transform(self, q: Float[Array, " nj"]) -> tuple[Float[Array, "3"], Float[Array, "3 3"]]:
        """Child marker frame in the parent marker frame: translation (3,), rotation (3, 3)."""


class RevoluteMotion(AbstractMotion):
    """Rotation by q [rad] about `axis`."""

    axis: Float[Array, "3"]
    n_coords: ClassVar[int] = 1
    kind: ClassVar[str] = "revolute"

    def transform(self, q):
        return jnp.zeros(3), axis_angle(self.axis, q[0])


class PrismaticMotion(AbstractMotion):
    """Translation by q [m] along `axis`."""

    axis: Float[Array, "3"]
    n_coords: ClassVar[int] = 1
    kind: ClassVar[str] = "prismatic"

    def transform(self, q):
        return self.axis * q[0], jnp.eye(3)


class CylindricalMotion(AbstractMotion):
    """Translation q[0] [m] along and rotation q[1] [rad] about `axis`."""

    axis: Float[Array, "3"]
    n_coords: ClassVar[int] = 2
    kind: ClassVar[str] = "cylindrical"

    def transform(self, q):
        return self.axis * q[0], axis_angle(self.axis, q[1])


class UniversalMotion(AbstractMotion):
    """Rotation q[0] about `axis1`, then q[1] about the once-rotated `axis2` (Cardan)."""

    axis1: Float[Array, "3"]
    axis2: Float[Array, "3"]
    n_coords: ClassVar[int] = 2
    kind: ClassVar[str] = "universal"

    def transform(self, q):
        return jnp.zeros(3), axis_angle(self.axis1, q[0]) @ axis_angle(self.axis2, q[1])


class SphericalMotion(AbstractMotion):
    """Free rotation; q is a rotation vector (3,) [rad]."""

    n_coords: ClassVar[int] = 3
    kind: ClassVar[str] = "spherical"

    def transform(self, q):
        return jnp.zeros(3), rotvec(q)


class FreeMotion(AbstractMotion):
    """Six DOF: q = (translation (3,) [m], rotation vector (3,) [rad])."""

    n_coords: ClassVar[int] = 6
    kind: ClassVar[str] = "free"

    def transform(self, q):
        return q[:3], rotvec(q[3:])


class FixedMotion(AbstractMotion):
    """No relative motion (weld)."""

    n_coords: ClassVar[int] = 0
    kind: ClassVar[str] = "fixed"

    def transform(self, q):
        return jnp.zeros(3), jnp.eye(3)


class Joint(eqx.Module):
    """A joint between the markers `parent` and `child` ("body" or "body.marker").

    **Fields:** `name`; `parent`; `child`; `motion`; `driver`: t -> q(t) prescribing the
    coordinates (they leave the unknowns); `actuator`: (t, q, qd) -> generalized force on the
    coordinates [N or N m]; `stiffness`, `damping`, `rest`: a linear spring-damper on the
    coordinates; `q0`, `qd0`: initial coordinates and rates of a free joint. Arrays have one
    entry per coordinate.
    """

    name: str = eqx.field(static=True)
    parent: str = eqx.field(static=True)
    child: str = eqx.field(static=True)
    motion: AbstractMotion
    driver: Callable | None
    actuator: Callable | None
    stiffness: Float[Array, " nj"]
    damping: Float[Array, " nj"]
    rest: Float[Array, " nj"]
    q0: Float[Array, " nj"]
    qd0: Float[Array, " nj"]

    def __init__(
        self,
        name,
        parent,
        child,
        motion,
        *,
        driver=None,
        actuator=None,
        stiffness=0.0,
        damping=0.0,
        rest=0.0,
        q0=0.0,
        qd0=0.0,
    ):
        who = f"joint {name!r}"
        if not isinstance(name, str) or not name:
            raise ValueError(f"a joint needs a non-empty name, got {name!r}")
        for side, ref in (("parent", parent), ("child", child)):
            if not isinstance(ref, str) or not ref:
                raise ValueError(f"{who}: {side} must be a marker name 'body' or 'body.marker'")
        if driver is not None and not callable(driver):
            raise ValueError(f"{who}: driver must be a function of time t -> q(t)")
        if actuator is not None and not callable(actuator):
            raise ValueError(f"{who}: actuator must be a function (t, q, qd) -> force")
        if driver is not None and actuator is not None:
            raise ValueError(f"{who}: a prescribed (driven) joint cannot also have an actuator")
        n = motion.n_coords

        def vec(x, what):
            a = jnp.asarray(x, dtype=float)
            a = jnp.broadcast_to(a, (n,)) if a.ndim == 0 else a
            if a.shape != (n,):
                raise ValueError(f"{who}: {what} must have {n} entries, got shape {a.shape}")
            return a

        self.name, self.parent, self.child, self.motion = name, parent, child, motion
        self.driver, self.actuator = driver, actuator
        self.stiffness, self.damping = vec(stiffness, "stiffness"), vec(damping, "damping")
        self.rest, self.q0, self.qd0 = vec(rest, "rest"), vec(q0, "q0"), vec(qd0, "qd0")

    @property
    def n_coords(self) -> int:
        return self.motion.n_coords

    def coordinates(self, t, q_free):
        """Joint coordinates at time t: the driver's value, or the given free coordinates."""
        if self.driver is None:
            return q_free
        return jnp.reshape(jnp.asarray(self.driver(t), dtype=float), (self.n_coords,))


def Revolute(name, parent, child, axis: ArrayLike = (0.0, 0.0, 1.0), **kw) -> Joint:
    """Revolute joint: rotation q [rad] about `axis` (parent marker frame)."""
    return Joint(name, parent, child, RevoluteMotion(_unit(axis, f"joint {name!r}")), **kw)


def Prismatic(name, parent, child, axis: ArrayLike = (1.0, 0.0, 0.0), **kw) -> Joint:
    """Prismatic joint: translation q [m] along `axis` (parent marker frame)."""
    return Joint(name, parent, child, PrismaticMotion(_unit(axis, f"joint {name!r}")), **kw)


def Cylindrical(name, parent, child, axis: ArrayLike = (0.0, 0.0, 1.0), **kw) -> Joint:
    """Cylindrical joint: q = (slide [m], angle [rad]) along/about `axis`."""
    return Joint(name, parent, child, CylindricalMotion(_unit(axis, f"joint {name!r}")), **kw)


def Universal(
    name,
    parent,
    child,
    axis1: ArrayLike = (1.0, 0.0, 0.0),
    axis2: ArrayLike = (0.0, 1.0, 0.0),
    **kw,
) -> Joint:
    """Universal (Cardan) joint: q = (angle about axis1, angle about the rotated axis2)."""
    a1, a2 = _unit(axis1, f"joint {name!r}"), _unit(axis2, f"joint {name!r}")
    if abs(float(a1 @ a2)) > 1.0 - 1e-9:
        raise ValueError(f"joint {name!r}: universal joint axes must not be parallel")
    return Joint(name, parent, child, UniversalMotion(a1, a2), **kw)


def Spherical(name, parent, child, **kw) -> Joint:
    """Spherical joint: q = rotation vector (3,) [rad]."""
    return Joint(name, parent, child, SphericalMotion(), **kw)


def Free(name, parent, child, **kw) -> Joint:
    """Free (six-DOF) joint: q = (translation (3,) [m], rotation vector (3,) [rad])."""
    return Joint(name, parent, child, FreeMotion(), **kw)


def Fixed(name, parent, child) -> Joint:
    """Fixed joint (weld): no coordinates."""
    return Joint(name, parent, child, FixedMotion())
