"""Closed-loop models shared by the tests (one structure each: one compilation)."""

from __future__ import annotations

import numpy as np

import jflex
from jflex import mbs

# a crank-rocker four-bar in the XY plane: ground link d, crank a, coupler b, rocker c
A, B, C, D = 0.1, 0.3, 0.25, 0.3


def bar(name, length, mass=1.0):
    """A slender rigid bar along its body x axis with an end marker."""
    i = mass * length**2 / 12.0
    return mbs.RigidBody(
        name,
        mass=mass,
        inertia=(1e-6 * mass * length**2, i, i),
        com=(length / 2, 0.0, 0.0),
        markers={"end": mbs.Frame((length, 0.0, 0.0))},
    )


def coupler_point(theta1):
    """Closed form: crank pin B, coupler-rocker pin C (assembly branch with C above BD)
    and the rocker angle theta4, for the crank angle theta1."""
    b_pin = np.array([A * np.cos(theta1), A * np.sin(theta1)])
    d_pin = np.array([D, 0.0])
    r = np.linalg.norm(d_pin - b_pin)
    ex = (d_pin - b_pin) / r
    x = (B**2 - C**2 + r**2) / (2 * r)
    y = np.sqrt(B**2 - x**2)
    c_pin = b_pin + x * ex + y * np.array([-ex[1], ex[0]])
    theta4 = np.arctan2(c_pin[1] - d_pin[1], c_pin[0] - d_pin[0])
    return b_pin, c_pin, theta4


def four_bar(
    theta1=np.pi / 3,
    omega=5.0,
    coupler_mass=1.0,
    closing="point-on-line",
    offset=0.0,
    g=0.0,
    stiffness=0.0,
    rest=0.0,
):
    """Crank-rocker four-bar (by default free: unforced, no gravity), started at crank
    angle theta1 and rate omega. Tree: pivot "A" (crank), pin "B" (coupler), pivot "D" (rocker); the loop
    closes at "C" with a point-on-line along z (the planar revolute). The initial coupler
    angle is off by 0.01 rad so the start must be assembled. `closing="revolute"` closes
    with a 3D revolute instead (redundant in a planar loop); `offset` [m] shifts the
    rocker pivot along x (too far: the loop cannot close). `g` [m/s^2] along -y and a
    torsion spring at "A" (`stiffness` [N m/rad], `rest` [rad]) load it (same structure)."""
    b_pin, c_pin, theta4 = coupler_point(theta1)
    theta2 = np.arctan2(c_pin[1] - b_pin[1], c_pin[0] - b_pin[0]) - theta1
    bodies = [
        mbs.RigidBody("base", mass=0.0, markers={"D": mbs.Frame((D + offset, 0.0, 0.0))}),
        bar("crank", A),
        bar("coupler", B, coupler_mass),
        bar("rocker", C),
    ]
    close = (
        mbs.PointOnLine("C", "coupler.end", "rocker.end", axis=(0, 0, 1))
        if closing == "point-on-line"
        else mbs.Revolute("C", "coupler.end", "rocker.end", axis=(0, 0, 1))
    )
    joints = [
        mbs.Fixed("weld", "ground", "base"),
        mbs.Revolute("A", "ground", "crank", q0=theta1, qd0=omega, stiffness=stiffness, rest=rest),
        mbs.Revolute("B", "crank.end", "coupler", q0=theta2 + 0.01),
        mbs.Revolute("D", "base.D", "rocker", q0=theta4),
        close,
    ]
    return jflex.Model(bodies, joints, gravity=(0.0, -g, 0.0))
