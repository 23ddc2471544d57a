"""Model builders and solver settings shared by the tests/mbs modules.

Compilation is keyed on a model's *structure* (names, joint kinds, element counts, flags,
the solver's static settings, the number of save times), never on its values. Every test
that can use one of these builders with other values therefore reuses one compiled
integrator; keep names and settings here, not in the test modules.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

import jflex
from jflex import mbs

G = 9.81

# Rigid models: Tsit5 at rtol 1e-10 (atol 1e-12): the integration error of every rigid
# check below is then ~1e-9 relative, far under the physics effects the tests look for.
RIGID = jflex.solvers.Explicit(method="tsit5", rtol=1e-10, atol=1e-12)
# The stiff beam (E x 1e4): Kvaerno5; 1e-8 keeps the integration error well below the
# ~1e-6 elastic difference between the stiff beam and the rigid body.
STIFF = jflex.solvers.Implicit(method="kvaerno5", rtol=1e-8, atol=1e-10)
N_PEND = 5  # save times of the single-pendulum runs (one compile for all of them)


class Torque(eqx.Module):
    """Actuator torque a + b t [N m] (an eqx.Module: its values are traced, never static)."""

    a: Array
    b: Array

    def __init__(self, a=0.0, b=0.0):
        self.a, self.b = jnp.asarray(a, dtype=float), jnp.asarray(b, dtype=float)

    def __call__(self, t, q, qd):
        return self.a + self.b * t


def pendulum(
    mass=1.0,
    length=1.0,
    inertia=np.zeros((3, 3)),
    com=None,
    g=G,
    q0=0.0,
    qd0=0.0,
    stiffness=0.0,
    damping=0.0,
    rest=0.0,
    torque=(0.0, 0.0),
) -> jflex.Model:
    """One rigid body "bob" on a revolute joint "pin" about global z at the origin.

    Its centre of mass hangs at (0, -length, 0) (or `com`); gravity g along -y, so q is the
    swing angle from the hanging position. A marker "tip" sits at the centre of mass. The
    joint carries a spring, a damper and an actuator a + b t (all zero by default), so that
    every single-pendulum check shares one structure (and one compile).
    """
    com = (0.0, -length, 0.0) if com is None else com
    bob = mbs.RigidBody("bob", mass, inertia=inertia, com=com, markers={"tip": mbs.Frame(com)})
    pin = mbs.Revolute(
        "pin",
        "ground",
        "bob",
        axis=(0.0, 0.0, 1.0),
        q0=q0,
        qd0=qd0,
        stiffness=stiffness,
        damping=damping,
        rest=rest,
        actuator=Torque(*torque),
    )
    return jflex.Model([bob], [pin], gravity=(0.0, -g, 0.0))


def double_pendulum(
    m=(1.0, 0.7),
    inertia=(np.zeros((3, 3)), np.zeros((3, 3))),
    com=((0.0, -0.5, 0.0), (0.0, -0.4, 0.0)),
    elbow=(0.0, -1.0, 0.0),
    elbow_rotation=np.eye(3),
    tip=(0.0, -0.8, 0.0),
    axes=((0.0, 0.0, 1.0), (0.0, 0.0, 1.0)),
    gravity=(0.0, -G, 0.0),
    q0=(0.0, 0.0),
    qd0=(0.0, 0.0),
) -> jflex.Model:
    """Two rigid links: "shoulder" (ground -> link1) and "elbow" (link1.elbow -> link2),
    both revolute. With the defaults a planar double pendulum; other axes and marker
    rotations make a 3D mechanism of the same structure."""
    link1 = mbs.RigidBody(
        "link1",
        m[0],
        inertia=inertia[0],
        com=com[0],
        markers={"elbow": mbs.Frame(elbow, elbow_rotation)},
    )
    link2 = mbs.RigidBody("link2", m[1], inertia=inertia[1], com=com[1], markers={"tip": tip})
    joints = [
        mbs.Revolute("shoulder", "ground", "link1", axis=axes[0], q0=q0[0], qd0=qd0[0]),
        mbs.Revolute("elbow", "link1.elbow", "link2", axis=axes[1], q0=q0[1], qd0=qd0[1]),
    ]
    return jflex.Model([link1, link2], joints, gravity=gravity)


T_JUMP, OMEGA = 0.3, 4.0


ARM_INERTIA = 0.03 + 0.8 * (0.6**2 + 0.1**2)  # about the elbow axis [kg m^2]


def hub_and_arm(rim=(0.0, 0.0, 0.0), qd0=1.5, stiffness=0.0) -> jflex.Model:
    """A driven hub (rate 0 -> OMEGA at T_JUMP about z, an impulsive start) carrying a free
    revolute arm "elbow" at its marker "rim" (with a torsion spring, zero by default); no
    gravity. The arm's centre of mass is off its joint axis."""
    hub = mbs.RigidBody("hub", 2.0, inertia=(0.1, 0.1, 0.2), markers={"rim": mbs.Frame(rim)})
    arm = mbs.RigidBody("arm", 0.8, inertia=(0.01, 0.02, 0.03), com=(0.6, 0.1, 0.0))
    joints = [
        mbs.Revolute("drive", "ground", "hub", driver=mbs.RateSteps((T_JUMP,), (OMEGA,))),
        mbs.Revolute("elbow", "hub.rim", "arm", q0=0.2, qd0=qd0, stiffness=stiffness),
    ]
    return jflex.Model([hub, arm], joints)


# A beam pendulum: L 1 m, rho A = 1 kg/m, I = 1e-7 m^4. The base material (E 1e9 Pa)
# sags about 1.2 % of L under its own weight; x 1e4 it sags 1.2e-6 L.
BEAM_L, BEAM_RHO, BEAM_A, BEAM_I = 1.0, 1000.0, 1e-3, 1e-7
BEAM_E, BEAM_G = 1e9, 4e8
# Stiffness-proportional Rayleigh damping b: modal damping ratio b w / 2, i.e. about 2 for
# the first bending mode of the stiff beam (w ~ 3.5e3 rad/s) and far above 1 for the
# higher ones, so the tiny elastic vibrations die out instead of forcing the implicit
# solver to resolve them (without it the 1 s run takes far more steps). It acts on the elastic
# rates only: the rigid-body limit is the same with or without it.
BEAM_DAMPING = 1e-3


def beam_pendulum(
    stiffening=1e4, q0=0.0, n_elements=2, g=G, pin_stiffness=0.0, pin_damping=0.0
) -> jflex.Model:
    """A FlexibleBody "beam" on a revolute joint "pin" about global z, root at the origin,
    starting horizontal along +x (q0 = 0), gravity along -y. A torsion spring and damper on
    the pin (zero by default) turn it into a cantilever of the same structure."""
    section = jflex.BeamSection(
        stiffening * BEAM_E, stiffening * BEAM_G, BEAM_RHO, BEAM_A, BEAM_I, BEAM_I
    )
    beam = jflex.Beam(BEAM_L, section, n_elements, damping_stiffness=BEAM_DAMPING)
    pin = mbs.Revolute(
        "pin",
        "ground",
        "beam",
        axis=(0.0, 0.0, 1.0),
        q0=q0,
        stiffness=pin_stiffness,
        damping=pin_damping,
    )
    return jflex.Model([mbs.FlexibleBody("beam", beam)], [pin], gravity=(0.0, -g, 0.0))


def beam_rigid_equivalent(q0=0.0) -> jflex.Model:
    """The beam pendulum with a rigid body of the beam's mass and inertia (the pendulum
    structure). About its centre: rod m L^2/12 about y and z plus the sections' rotary
    inertia rho L Iy, rho L Iz (the Rayleigh beam has it), polar rho L (Iy + Iz) about x."""
    m = BEAM_RHO * BEAM_A * BEAM_L
    rot = BEAM_RHO * BEAM_L * BEAM_I
    J = np.diag([2.0 * rot, m * BEAM_L**2 / 12 + rot, m * BEAM_L**2 / 12 + rot])
    return pendulum(mass=m, inertia=J, com=(BEAM_L / 2, 0.0, 0.0), q0=q0)


def random_rotation(rng) -> np.ndarray:
    """A random proper rotation matrix."""
    Q, R = np.linalg.qr(rng.normal(size=(3, 3)))
    Q = Q * np.sign(np.diag(R))
    return Q if np.linalg.det(Q) > 0 else -Q


def random_inertia(rng, scale=1.0) -> np.ndarray:
    """A random, clearly positive definite, triaxial inertia tensor (off-diagonal terms)."""
    Q = random_rotation(rng)
    d = scale * np.array([1.0, 1.6, 2.2]) * rng.uniform(0.8, 1.2, 3)
    d[2] = min(d[2], d[0] + d[1] - 1e-3)  # triangle inequality of principal moments
    return Q @ np.diag(d) @ Q.T


@eqx.filter_jit
def energies(model, ts, q, qd):
    """Kinetic, gravity and strain energy [J] at saved states (one compile per structure)."""
    a = mbs.assemble

    def one(t, q, qd):
        return jnp.stack(
            [
                a.kinetic_energy(model, q, qd, t),
                a.gravity_energy(model, q, t),
                a.strain_energy(model, q),
            ]
        )

    return jax.vmap(one)(ts, q, qd)
