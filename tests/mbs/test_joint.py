"""Joints: the relative motion each kind allows, springs/dampers/actuators on its
coordinates, and its construction errors.

Kinematics are checked through the whole pose assembly: a moving parent body (on a Free
joint) carries a marker with an arbitrary frame, the joint attaches a child body by
another arbitrary marker frame, and the child marker's frame seen from the parent marker
must be exactly the joint's transform, computed here independently with scipy.
"""

import numpy as np
import pytest
from mbs_models import random_rotation
from scipy.spatial.transform import Rotation

import jflex
from jflex import mbs
from jflex.mbs import assemble


def _rv(v):
    return Rotation.from_rotvec(np.asarray(v, dtype=float)).as_matrix()


def _unit(a):
    a = np.asarray(a, dtype=float)
    return a / np.linalg.norm(a)


A1, A2 = np.array([0.3, -1.0, 2.0]), np.array([1.0, 0.4, 0.1])  # not unit, not orthogonal

# kind -> (constructor kwargs, expected (translation, rotation) in the parent marker frame)
KINDS = {
    "revolute": (
        lambda n, p, c: mbs.Revolute(n, p, c, axis=A1),
        lambda q: (np.zeros(3), _rv(_unit(A1) * q[0])),
        1,
    ),
    "prismatic": (
        lambda n, p, c: mbs.Prismatic(n, p, c, axis=A1),
        lambda q: (_unit(A1) * q[0], np.eye(3)),
        1,
    ),
    "cylindrical": (
        lambda n, p, c: mbs.Cylindrical(n, p, c, axis=A1),
        lambda q: (_unit(A1) * q[0], _rv(_unit(A1) * q[1])),
        2,
    ),
    "universal": (
        lambda n, p, c: mbs.Universal(n, p, c, axis1=A1, axis2=A2),
        # q[1] about axis2 after it was turned by q[0] about axis1
        lambda q: (np.zeros(3), _rv(_unit(A1) * q[0]) @ _rv(_unit(A2) * q[1])),
        2,
    ),
    "spherical": (
        lambda n, p, c: mbs.Spherical(n, p, c),
        lambda q: (np.zeros(3), _rv(q)),
        3,
    ),
    "free": (
        lambda n, p, c: mbs.Free(n, p, c),
        lambda q: (np.asarray(q[:3]), _rv(q[3:])),
        6,
    ),
    "fixed": (lambda n, p, c: mbs.Fixed(n, p, c), lambda q: (np.zeros(3), np.eye(3)), 0),
}


def _two_bodies(kind, rng):
    make, _, _ = KINDS[kind]
    base = mbs.RigidBody(
        "base", 1.0, markers={"p": mbs.Frame(rng.normal(size=3), random_rotation(rng))}
    )
    child = mbs.RigidBody(
        "child", 1.0, markers={"c": mbs.Frame(rng.normal(size=3), random_rotation(rng))}
    )
    joints = [mbs.Free("float", "ground", "base"), make("j", "base.p", "child.c")]
    return jflex.Model([base, child], joints)


@pytest.mark.parametrize("kind", list(KINDS))
def test_child_marker_follows_the_joint_transform(kind):
    rng = np.random.default_rng(sorted(KINDS).index(kind))
    model = _two_bodies(kind, rng)
    _, expected, n = KINDS[kind]
    assert model.joint("j").n_coords == n == model.n_coords - 6
    for _ in range(3):
        q = rng.normal(size=model.n_coords)
        rp, Ap = assemble.marker_pose(model, q, 0.0, "base.p")
        rc, Ac = assemble.marker_pose(model, q, 0.0, "child.c")
        t_exp, R_exp = expected(q[6:])
        # one pass of composed 3x3 products: round-off ~1e-15
        np.testing.assert_allclose(np.asarray(Ap).T @ (rc - rp), t_exp, atol=1e-13)
        np.testing.assert_allclose(np.asarray(Ap).T @ Ac, R_exp, atol=1e-13)
        # and the child body's frame is where its marker puts it
        R, A, _ = assemble.body_poses(model, q, 0.0)[1]
        c = model.body("child").markers["c"]
        np.testing.assert_allclose(R + A @ c.position, rc, atol=1e-13)
        np.testing.assert_allclose(A @ c.rotation, Ac, atol=1e-13)


def test_rotations_are_proper_and_revolute_keeps_its_axis():
    rng = np.random.default_rng(4)
    j = mbs.Revolute("r", "ground", "b", axis=A1)
    for q in rng.normal(size=(5, 1)) * 3.0:
        t, R = j.motion.transform(q)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-14)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-14)
        np.testing.assert_allclose(R @ _unit(A1), _unit(A1), atol=1e-14)
        assert np.trace(R) == pytest.approx(1.0 + 2.0 * np.cos(q[0]), abs=1e-14)
    # the spherical joint's rotation vector is smooth through zero
    s = mbs.Spherical("s", "ground", "b")
    np.testing.assert_allclose(s.motion.transform(np.zeros(3))[1], np.eye(3), atol=0)
    tiny = np.array([1e-9, -2e-9, 3e-9])
    np.testing.assert_allclose(s.motion.transform(tiny)[1], _rv(tiny), atol=1e-16)


def test_spring_damper_and_actuator_forces_per_coordinate():
    """f = -k (q - rest) - c qd + actuator(t, q, qd), each coordinate with its own values."""
    act = lambda t, q, qd: np.array([0.5 * t, -q[1] * qd[0]])
    j = mbs.Cylindrical(
        "c",
        "ground",
        "b",
        stiffness=(2.0, 3.0),
        damping=(0.1, 0.2),
        rest=(0.5, -1.0),
        actuator=act,
    )
    model = jflex.Model([mbs.RigidBody("b", 1.0)], [j])
    q, qd, t = np.array([0.7, 0.3]), np.array([-0.4, 2.0]), 1.5
    f = assemble.joint_forces(model, q, qd, t)
    expected = [
        -2.0 * (0.7 - 0.5) - 0.1 * -0.4 + 0.5 * 1.5,
        -3.0 * (0.3 + 1.0) - 0.2 * 2.0 - 0.3 * -0.4,
    ]
    np.testing.assert_allclose(f, expected, rtol=1e-14)
    # the spring's energy is part of the strain energy
    assert float(assemble.strain_energy(model, q)) == pytest.approx(
        0.5 * 2.0 * 0.2**2 + 0.5 * 3.0 * 1.3**2, rel=1e-14
    )


def test_scalar_values_broadcast_and_driver_sets_coordinates():
    j = mbs.Spherical("s", "ground", "b", stiffness=2.0, q0=0.1)
    np.testing.assert_array_equal(j.stiffness, [2.0, 2.0, 2.0])
    np.testing.assert_array_equal(j.q0, [0.1, 0.1, 0.1])
    d = mbs.Revolute("r", "ground", "b", driver=mbs.SpinUp(2.0, 1.0))
    free = np.array([9.0])
    assert float(d.coordinates(3.0, free)[0]) == pytest.approx(2.0 * (3.0 - 0.5))
    np.testing.assert_array_equal(mbs.Revolute("f", "ground", "b").coordinates(3.0, free), free)


# ------------------------------------------------------------------------------ errors
def test_zero_or_non_finite_axis():
    with pytest.raises(ValueError, match="joint 'r'.*non-zero 3-vector"):
        mbs.Revolute("r", "ground", "b", axis=(0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="joint 'p'.*non-zero 3-vector"):
        mbs.Prismatic("p", "ground", "b", axis=(np.nan, 1.0, 0.0))
    with pytest.raises(ValueError, match="joint 'u'.*non-zero"):
        mbs.Universal("u", "ground", "b", axis1=(1.0, 0.0, 0.0), axis2=(0.0, 0.0, 0.0))


@pytest.mark.parametrize("axis2", [(2.0, 0.0, 0.0), (-1.0, 0.0, 0.0), (1.0, 1e-12, 0.0)])
def test_parallel_universal_axes(axis2):
    with pytest.raises(ValueError, match="joint 'u'.*must not be parallel"):
        mbs.Universal("u", "ground", "b", axis1=(1.0, 0.0, 0.0), axis2=axis2)


def test_driver_and_actuator_together():
    with pytest.raises(ValueError, match="joint 'r'.*cannot also have an actuator"):
        mbs.Revolute("r", "ground", "b", driver=mbs.SpinUp(), actuator=lambda t, q, qd: 0.0 * q)


@pytest.mark.parametrize("field", ["q0", "qd0", "stiffness", "damping", "rest"])
def test_wrong_size_joint_values(field):
    with pytest.raises(ValueError, match=f"joint 'u': {field} must have 2 entries"):
        mbs.Universal("u", "ground", "b", **{field: (0.1, 0.2, 0.3)})


def test_non_callable_driver_or_actuator_and_bad_names():
    with pytest.raises(ValueError, match="joint 'r': driver must be a function"):
        mbs.Revolute("r", "ground", "b", driver=3.0)
    with pytest.raises(ValueError, match="joint 'r': actuator must be a function"):
        mbs.Revolute("r", "ground", "b", actuator=(1.0,))
    with pytest.raises(ValueError, match="non-empty name"):
        mbs.Revolute("", "ground", "b")
    with pytest.raises(ValueError, match="joint 'r': child must be a marker name"):
        mbs.Revolute("r", "ground", "")
