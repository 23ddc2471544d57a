"""The paper's spin-up beam built in Exudyn (the yardstick of benchmarks/compare_exudyn.py).

Exudyn's 2D ANCF cable (Euler-Bernoulli, geometrically exact: stiffening without any
foreshortening model) with the root node clamped to the hub: its position held at the axis
and its slope vector prescribed to (cos theta(t), sin theta(t)) of paper eq. 4.1, by
coordinate constraints with offset user functions. Generalized-alpha (spectral radius 0.9,
as the reference files), fixed step. Needs ``pip install exudyn`` (the `bench` extra).
"""

from __future__ import annotations

import math
import time

import numpy as np

SPINUP = dict(length=10.0, area=4e-4, density=3000.0, second_moment=2e-7, youngs_modulus=7e10)


def hub_angle(t, omega_s=6.0, T_s=15.0):
    """theta(t) of paper eq. 4.1 [rad]."""
    if t < T_s:
        return (
            omega_s
            / T_s
            * (0.5 * t**2 + (T_s / (2 * math.pi)) ** 2 * (math.cos(2 * math.pi * t / T_s) - 1.0))
        )
    return omega_s * (t - 0.5 * T_s)


def _theta_symbolic(t, omega_s=6.0, T_s=15.0):
    """hub_angle as an Exudyn symbolic expression (compiled to C++, no Python callback)."""
    import exudyn

    esym = exudyn.symbolic

    a = (
        omega_s
        / T_s
        * (0.5 * t * t + (T_s / (2 * math.pi)) ** 2 * (esym.cos(2 * math.pi / T_s * t) - 1.0))
    )
    return esym.IfThenElse(t < T_s, a, omega_s * (t - 0.5 * T_s))


def spin_up(n_elements=8, n_steps=4000, t1=20.0, save_dt=0.01, spectral_radius=0.9, symbolic=True):
    """Build and solve the flexible spin-up beam; returns (t, tip_transverse, tip_axial,
    build_s, solve_s): the tip displacement in the hub frame (as the reference CSV) and the
    wall times of building + assembling and of ``SolveDynamic``."""
    import exudyn as exu
    from exudyn.itemInterface import (
        CoordinateConstraint,
        MarkerNodeCoordinate,
        NodePoint2DSlope1,
        NodePointGround,
        ObjectANCFCable2D,
        SensorNode,
    )

    p = SPINUP
    L, ne = p["length"], n_elements
    t_build = time.perf_counter()
    SC = exu.SystemContainer()
    mbs = SC.AddSystem()
    nodes = [
        mbs.AddNode(NodePoint2DSlope1(referenceCoordinates=[L * i / ne, 0.0, 1.0, 0.0]))
        for i in range(ne + 1)
    ]
    for i in range(ne):
        mbs.AddObject(
            ObjectANCFCable2D(
                physicsLength=L / ne,
                physicsMassPerLength=p["density"] * p["area"],
                physicsBendingStiffness=p["youngs_modulus"] * p["second_moment"],
                physicsAxialStiffness=p["youngs_modulus"] * p["area"],
                nodeNumbers=[nodes[i], nodes[i + 1]],
            )
        )
    ground = mbs.AddNode(NodePointGround(referenceCoordinates=[0.0, 0.0, 0.0]))
    m_ground = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=ground, coordinate=0))
    # root: x, y held; slope (1 + dx', dy') = (cos theta, sin theta)
    if symbolic:  # Exudyn's symbolic user functions run in C++
        esym = exu.symbolic
        from exudyn.advancedUtilities import CreateSymbolicUserFunction

        def slope_x(mbs, t, item, off):
            return esym.cos(_theta_symbolic(t)) - 1.0

        def slope_y(mbs, t, item, off):
            return esym.sin(_theta_symbolic(t))

        offsets = {
            c: CreateSymbolicUserFunction(
                mbs, f, "offsetUserFunction", itemTypeName="ObjectConnectorCoordinate"
            )
            for c, f in ((2, slope_x), (3, slope_y))
        }
    else:
        offsets = {
            2: lambda mbs, t, item, off: math.cos(hub_angle(t)) - 1.0,
            3: lambda mbs, t, item, off: math.sin(hub_angle(t)),
        }
    for c in range(4):
        m = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=nodes[0], coordinate=c))
        kw = {"offsetUserFunction": offsets[c]} if c in offsets else {}
        mbs.AddObject(CoordinateConstraint(markerNumbers=[m_ground, m], **kw))
    sensor = mbs.AddSensor(
        SensorNode(
            nodeNumber=nodes[-1],
            storeInternal=True,
            writeToFile=False,
            outputVariableType=exu.OutputVariableType.Position,
        )
    )
    mbs.Assemble()
    s = exu.SimulationSettings()
    s.timeIntegration.numberOfSteps = int(n_steps)
    s.timeIntegration.endTime = float(t1)
    s.timeIntegration.generalizedAlpha.spectralRadius = spectral_radius
    s.timeIntegration.verboseMode = 0
    s.solutionSettings.writeSolutionToFile = False
    s.solutionSettings.sensorsWritePeriod = save_dt
    t_build = time.perf_counter() - t_build
    t_solve, cpu = time.perf_counter(), time.process_time()
    exu.SolveDynamic(mbs, s)
    t_solve = time.perf_counter() - t_solve
    print(f"  exudyn SolveDynamic: wall {t_solve:.3f} s, cpu {time.process_time() - cpu:.3f} s")
    data = np.asarray(mbs.GetSensorStoredData(sensor))
    t, x, y = data[:, 0], data[:, 1], data[:, 2]
    th = np.array([hub_angle(ti) for ti in t])
    c, sn = np.cos(th), np.sin(th)
    axial = c * x + sn * y - L
    transverse = -sn * x + c * y
    return t, transverse, axial, t_build, t_solve


if __name__ == "__main__":
    import jflex

    ref = np.genfromtxt(
        jflex.examples.reference_dir() / "spinup_flexible.csv", delimiter=",", names=True
    )
    import sys

    kw = dict(n_steps=400, t1=2.0) if "--short" in sys.argv else {}
    t, v, u, tb, ts = spin_up(symbolic="--python" not in sys.argv, **kw)
    ref = {k: ref[k][ref["t"] <= t[-1] + 1e-9] for k in ("t", "tip_transverse")}
    vi = np.interp(ref["t"], t, v)
    print(
        f"build {tb:.3f} s, solve {ts:.3f} s, peak {v.min():.5f} m, "
        f"max err {np.max(np.abs(vi - ref['tip_transverse'])):.2e} m"
    )
