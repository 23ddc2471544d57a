"""Model structure (the spanning tree, coordinate layout, initial state, look-ups) and the
build-time errors of a structurally bad model, each naming the culprit."""

import numpy as np
import pytest

import jflex
from jflex import mbs


def _beam(n=2):
    return jflex.Beam(1.0, jflex.BeamSection(1e7, 4e6, 1000.0, 1e-3, 1e-7), n)


def _rigid(name, **kw):
    return mbs.RigidBody(name, 1.0, **kw)


def _arm():
    """ground -pin-> link -(driven) hub-> rotor -weld-> beam (flexible) -wrist-> hand.

    Joints are listed out of tree order on purpose."""
    bodies = [
        _rigid("link", markers={"end": mbs.Frame((1.0, 0.0, 0.0))}),
        mbs.FlexibleBody("beam", _beam(2), markers={"mid": 0.5}),
        _rigid("hand"),
        _rigid("rotor"),
    ]
    joints = [
        mbs.Universal("wrist", "beam.tip", "hand", q0=(0.1, 0.2), qd0=(0.3, 0.4)),
        mbs.Fixed("weld", "rotor", "beam"),
        mbs.Revolute("hub", "link.end", "rotor", driver=mbs.RateSteps((0.5, 1.5), (1.0, -2.0))),
        mbs.Revolute("pin", "ground", "link", q0=0.7, qd0=-0.2),
    ]
    return jflex.Model(bodies, joints)


# ---------------------------------------------------------------------------- structure
def test_tree_order_and_coordinate_layout():
    model = _arm()
    # joints sorted from the ground outward (breadth first)
    assert [j.name for j in model.joints] == ["pin", "hub", "weld", "wrist"]
    top = model.topology
    names = top.body_names
    assert [names[c] for c in top.child_body] == ["link", "rotor", "beam", "hand"]
    assert [(-1 if p < 0 else names[p]) for p in top.parent_body] == [-1, "link", "rotor", "beam"]
    # free joint coordinates first (pin 1, wrist 2; the driven hub and the weld have none),
    # then the beam's 12 elastic coordinates (2 clamped-free elements)
    assert top.joint_slices == ((0, 1), None, None, (1, 3))
    assert model.n_coords == 3 + 12
    assert top.elastic_slices[names.index("beam")] == (3, 15)
    for rigid in ("link", "hand", "rotor"):
        a, e = top.elastic_slices[names.index(rigid)]
        assert a == e
    cn = model.coordinate_names()
    assert cn[:3] == ("pin[0]", "wrist[0]", "wrist[1]")
    assert cn[3] == "beam.node1.u" and cn[-1] == "beam.node2.theta_z"


def test_initial_state_and_lookups():
    model = _arm()
    q, qd = model.initial_state()
    np.testing.assert_array_equal(q, [0.7, 0.1, 0.2] + [0.0] * 12)
    np.testing.assert_array_equal(qd, [-0.2, 0.3, 0.4] + [0.0] * 12)
    assert model.elastic_coords(np.arange(15.0), "beam").tolist() == list(np.arange(3.0, 15.0))
    assert model.flexible_bodies() == ("beam",)
    assert model.jump_times() == (0.5, 1.5)
    assert model.body("hand").name == "hand" and model.joint("weld").name == "weld"
    with pytest.raises(ValueError, match="no body named 'hnad'; did you mean 'hand'"):
        model.body("hnad")
    with pytest.raises(ValueError, match="no joint named 'wirst'; did you mean 'wrist'"):
        model.joint("wirst")


def test_smoothed_rate_steps_have_no_jumps():
    drv = mbs.RateSteps((0.5,), (1.0,), smoothing=0.1)
    model = jflex.Model([_rigid("b")], [mbs.Revolute("r", "ground", "b", driver=drv)])
    assert model.jump_times() == () and model.n_coords == 0


# ------------------------------------------------------------------------------- errors
def test_body_not_connected_to_ground():
    with pytest.raises(ValueError, match="body 'loose' is not connected to the ground"):
        jflex.Model([_rigid("a"), _rigid("loose")], [mbs.Revolute("j", "ground", "a")])
    # connected to another body, but that pair hangs in the air
    with pytest.raises(ValueError, match="body '(c|d)' is not connected to the ground"):
        jflex.Model(
            [_rigid("a"), _rigid("c"), _rigid("d")],
            [mbs.Revolute("j", "ground", "a"), mbs.Revolute("k", "c", "d")],
        )


def test_missing_body_with_suggestion():
    with pytest.raises(
        ValueError, match=r"joint 'j' \(child\): no body named 'lnk'; did you mean 'link'"
    ):
        jflex.Model([_rigid("link")], [mbs.Revolute("j", "ground", "lnk")])
    with pytest.raises(ValueError, match=r"joint 'j' \(parent\): no body named 'gruond'.*'ground'"):
        jflex.Model([_rigid("link")], [mbs.Revolute("j", "gruond", "link")])


def test_missing_marker_with_suggestion():
    bodies = [
        _rigid("link", markers={"elbow": mbs.Frame((1.0, 0.0, 0.0))}),
        _rigid("hand"),
        mbs.FlexibleBody("beam", _beam(1)),
    ]
    with pytest.raises(
        ValueError,
        match=r"joint 'j2' \(parent\): body 'link' has no marker 'elbw'.*did you mean 'elbow'",
    ):
        jflex.Model(
            bodies,
            [
                mbs.Revolute("j1", "ground", "link"),
                mbs.Revolute("j2", "link.elbw", "hand"),
                mbs.Fixed("j3", "link", "beam"),
            ],
        )
    with pytest.raises(ValueError, match="body 'beam' has no marker 'tp'.*did you mean 'tip'"):
        jflex.Model(
            bodies,
            [
                mbs.Revolute("j1", "ground", "link"),
                mbs.Fixed("j3", "link", "beam"),
                mbs.Revolute("j2", "beam.tp", "hand"),
            ],
        )
    with pytest.raises(ValueError, match="load 'push': body 'hand' has no marker 'pad'"):
        jflex.Model(
            [_rigid("hand")],
            [mbs.Revolute("j", "ground", "hand")],
            loads=[mbs.PointForce("push", "hand.pad", (1.0, 0.0, 0.0))],
        )


def test_duplicate_names():
    with pytest.raises(ValueError, match="two bodies are named 'a'"):
        jflex.Model(
            [_rigid("a"), _rigid("a")],
            [mbs.Revolute("j", "ground", "a"), mbs.Revolute("k", "a", "a")],
        )
    with pytest.raises(ValueError, match="two joints are named 'j'"):
        jflex.Model(
            [_rigid("a"), _rigid("b")],
            [mbs.Revolute("j", "ground", "a"), mbs.Revolute("j", "a", "b")],
        )
    with pytest.raises(ValueError, match="'ground' is reserved"):
        jflex.Model([_rigid("ground")], [])


@pytest.mark.parametrize(
    "joints, cut",
    [
        # two joints from the ground to the same body
        ([("j1", "ground", "a"), ("j2", "ground", "a")], "j2"),
        # a triangle: ground-a, ground-b, a-b
        ([("j1", "ground", "a"), ("j2", "ground", "b"), ("j3", "a", "b")], "j3"),
        # a loop further out: ground-a-b-c and c closing back on b's parent a
        ([("j1", "ground", "a"), ("j2", "a", "b"), ("j3", "b", "c"), ("j4", "c", "a")], "j4"),
    ],
)
def test_closed_loops_get_a_cut_joint(joints, cut):
    """The breadth-first spanning tree keeps the first joint reaching each body; the joint
    that closes the loop becomes the cut joint with its 5 revolute constraint rows."""
    bodies = [_rigid(n) for n in "abc"]
    js = [mbs.Revolute(*j) for j in joints]
    used = {j[2] for j in joints}
    bodies = [b for b in bodies if b.name in used]
    model = jflex.Model(bodies, js)
    assert [j.name for j in model.cut_joints] == [cut]
    assert model.n_constraints == 5
    assert cut not in [j.name for j in model.joints]
    assert model.n_coords == len(joints) - 1


def test_cut_joint_cannot_carry_a_driver_or_spring():
    bodies = [_rigid("a")]
    with pytest.raises(ValueError, match="joint 'j2' closes a kinematic loop.*a driver"):
        jflex.Model(
            bodies,
            [
                mbs.Revolute("j1", "ground", "a"),
                mbs.Revolute("j2", "ground", "a", driver=lambda t: t),
            ],
        )
    with pytest.raises(ValueError, match="joint 'j2' closes a kinematic loop.*a spring"):
        jflex.Model(
            bodies,
            [mbs.Revolute("j1", "ground", "a"), mbs.Revolute("j2", "ground", "a", stiffness=1.0)],
        )


def test_point_on_line_is_never_a_tree_joint():
    """A body reached only through a point-on-line joint is not connected to the ground."""
    with pytest.raises(ValueError, match="body 'a' is not connected to the ground"):
        jflex.Model([_rigid("a")], [mbs.PointOnLine("s", "ground", "a")])


def test_child_side_on_a_beam_must_be_its_root():
    bodies = [mbs.FlexibleBody("beam", _beam(2), markers={"mid": 0.5})]
    for ref in ("beam.tip", "beam.mid", "beam.root"):
        with pytest.raises(
            ValueError, match=f"joint 'j': its child side '{ref}' must be the body frame of 'beam'"
        ):
            jflex.Model(bodies, [mbs.Revolute("j", "ground", ref)])
    jflex.Model(bodies, [mbs.Revolute("j", "ground", "beam")])  # the body frame is fine


def test_ground_as_child_or_with_a_marker():
    with pytest.raises(ValueError, match="joint 'j': the ground must be the parent side"):
        jflex.Model([_rigid("a")], [mbs.Revolute("j", "a", "ground")])
    with pytest.raises(ValueError, match="the ground has only its own frame"):
        jflex.Model([_rigid("a")], [mbs.Revolute("j", "ground.pivot", "a")])
    with pytest.raises(ValueError, match="joint 'j' connects body 'a' to itself"):
        jflex.Model([_rigid("a")], [mbs.Revolute("k", "ground", "a"), mbs.Revolute("j", "a", "a")])


@pytest.mark.parametrize("mass", [-1.0, np.nan, np.inf])
def test_bad_mass(mass):
    with pytest.raises(ValueError, match="rigid body 'bob': mass must be finite and >= 0"):
        mbs.RigidBody("bob", mass)


def test_bad_inertia_and_markers_and_loads():
    with pytest.raises(ValueError, match="rigid body 'bob': inertia must be positive semidefinite"):
        mbs.RigidBody("bob", 1.0, inertia=(1.0, -1.0, 1.0))
    with pytest.raises(ValueError, match=r"rigid body 'bob': inertia must be \(3, 3\) or \(3,\)"):
        mbs.RigidBody("bob", 1.0, inertia=(1.0, 1.0))
    with pytest.raises(ValueError, match="marker beam.far at x = 1.5 m lies outside beam 'beam'"):
        mbs.FlexibleBody("beam", _beam(1), markers={"far": 1.5})
    with pytest.raises(ValueError, match="load 'f': frame must be 'global' or 'marker'"):
        mbs.PointForce("f", "a", (1.0, 0.0, 0.0), frame="body")
    with pytest.raises(ValueError, match="'a' is not a body"):
        jflex.Model(["a"], [])
    with pytest.raises(ValueError, match="is not a joint"):
        jflex.Model([_rigid("a")], [("j", "ground", "a")])


def test_markers_as_fractions_of_a_traced_length():
    """Markers in metres need a concrete length; fractions place them on a beam whose
    length is a jit/grad parameter, at the same point as x = f L."""
    import jax

    b = _beam(2)
    by_x = mbs.FlexibleBody("beam", b, markers={"mid": 0.5 * float(b.length)})
    by_f = mbs.FlexibleBody("beam", b, fractions={"mid": 0.5})
    assert by_x.marker_fractions == by_f.marker_fractions

    def frac(L):
        beam = jflex.Beam(L, jflex.BeamSection(1e7, 4e6, 1000.0, 1e-3, 1e-7), 2)
        with pytest.raises(ValueError, match="need a concrete beam length.*fractions="):
            mbs.FlexibleBody("beam", beam, markers={"mid": 0.5})
        return mbs.FlexibleBody("beam", beam, fractions={"mid": 0.5}).beam.length

    assert float(jax.jit(frac)(2.0)) == 2.0
    with pytest.raises(ValueError, match=r"marker beam.mid: fraction 1.5 of the length"):
        mbs.FlexibleBody("beam", b, fractions={"mid": 1.5})
    with pytest.raises(ValueError, match="marker beam.mid is given both"):
        mbs.FlexibleBody("beam", b, markers={"mid": 0.1}, fractions={"mid": 0.5})


@pytest.mark.parametrize(
    "make, message",
    [
        (
            lambda: jflex.Model(
                [_rigid("a")], [mbs.Revolute("j", "ground", "a")], gravity=(0.0, -9.81)
            ),
            r"Model: gravity must be of shape \(3,\), got shape \(2,\)",
        ),
        (
            lambda: jflex.Model(
                [_rigid("a")], [mbs.Revolute("j", "ground", "a")], gravity=(0, np.nan, 0)
            ),
            "Model: gravity must be finite, got",
        ),
        (
            lambda: mbs.PointForce("push", "a", (1.0, 2.0)),
            r"load 'push': force must be of shape \(3,\), got shape \(2,\)",
        ),
        (
            lambda: mbs.PointForce("push", "a", (1.0, np.inf, 0.0)),
            "load 'push': force must be finite",
        ),
        (
            lambda: mbs.RigidBody("bob", 1.0, com=(0.0, 1.0)),
            r"rigid body 'bob': com must be of shape \(3,\)",
        ),
        (
            lambda: mbs.RigidBody("bob", 1.0, inertia=(1.0, np.nan, 1.0)),
            "rigid body 'bob': inertia must be finite",
        ),
        (lambda: mbs.RigidBody("bob", [1.0, 2.0]), "rigid body 'bob': mass must be a scalar"),
        (lambda: mbs.Frame((0.0, 1.0)), r"Frame: position must be of shape \(3,\)"),
        (lambda: mbs.Frame(rotation=np.full((3, 3), np.nan)), "Frame: rotation must be finite"),
        (lambda: mbs.Revolute("pin", "ground", "a", q0=np.nan), "joint 'pin': q0 must be finite"),
        (
            lambda: mbs.Revolute("pin", "ground", "a", stiffness=np.inf),
            "joint 'pin': stiffness must be finite",
        ),
    ],
)
def test_bad_shapes_and_non_finite_values_name_the_field(make, message):
    with pytest.raises(ValueError, match=message):
        make()


def test_marker_errors_name_the_body_and_marker():
    with pytest.raises(
        ValueError, match=r"rigid body 'hub': marker 'rim': Frame: position must be"
    ):
        mbs.RigidBody("hub", 1.0, markers={"rim": (0.3, 0.0)})
    turned = np.array([[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    with pytest.raises(ValueError, match="Frame: rotation must be orthonormal"):
        mbs.Frame(rotation=turned)


@pytest.mark.parametrize("value", [None, "2.0", True])
def test_numbers_that_are_not_numbers_are_named(value):
    with pytest.raises(ValueError, match="rigid body 'hub': mass must be a number, got"):
        mbs.RigidBody("hub", value)
    with pytest.raises(ValueError, match="SpinUp: omega_s must be a number, got"):
        mbs.SpinUp(value, 1.0)


@pytest.mark.parametrize("field", ["stiffness", "damping"])
def test_joint_springs_and_dampers_are_not_negative(field):
    with pytest.raises(ValueError, match=rf"joint 'pin': {field} must be finite and >= 0"):
        mbs.Revolute("pin", "ground", "a", **{field: -1.0})
