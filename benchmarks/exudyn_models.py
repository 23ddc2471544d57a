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

# Exudyn's solver settings of every timed run, as dotted ``exu.SimulationSettings`` paths
# (printed next to the figures by compare_exudyn.py and written into RESULTS.md).
# Sources: the field descriptions of exudyn 1.13.6 (``SimulationSettings().
# GetDictionaryWithTypeInfo()``, the text of Exudyn's docs, "SimulationSettings") and
# Exudyn's own rotating-cable example (docs/RST/Examples/ANCFrotatingCable2D.rst: modified
# Newton, relativeTolerance 1e-6, EigenSparse). Newton stops when |residual|_2 /
# n_coordinates <= absoluteTolerance or the residual has dropped by relativeTolerance.
# Exudyn's default absoluteTolerance (1e-10) lies below the round-off floor of the spin-up
# beam's residual (it grows with EA/le): Newton never meets it and, with the default
# adaptiveStep, the step is halved and grown again all run long (4 el., 2000 steps: 24637
# steps taken, 115314 Newton iterations). 1e-5 (about relativeTolerance x the centrifugal
# load m omega^2 L / 2 = 2.2e3 N) is met; 1e-7 to 1e-4 give the same tip to 2e-7 m.
# Fixed step (adaptiveStep off), so that a Newton failure stops the run instead of
# silently shrinking the step. A Jacobian per step (modifiedNewtonJacUpdatePerStep) halves
# the Newton iterations of the spin-up (1.5-1.9x faster, tip within 2e-6 m); it does not pay
# on the manipulator. Linear solver: EXUdense up to 4 elements (spin-up 4 el.: 0.08 s against
# EigenSparse's 0.10 s), EigenSparse above (equal at 8 elements, 1.4x faster at 32):
# spinup_settings / manipulator_settings. benchmarks/exudyn_settings_check.py measures this.
SPINUP_SETTINGS = {
    "timeIntegration.generalizedAlpha.spectralRadius": 0.9,
    "timeIntegration.adaptiveStep": False,
    "timeIntegration.newton.useModifiedNewton": True,
    "timeIntegration.newton.modifiedNewtonJacUpdatePerStep": True,
    "timeIntegration.newton.relativeTolerance": 1e-8,
    "timeIntegration.newton.absoluteTolerance": 1e-5,
    "linearSolver.solverType": "EigenSparse",
    "timeIntegration.verboseMode": 0,
    "solution.file.write": False,
    "solution.sensors.active": True,  # the tip sensor, stored internally (no file)
    "show.computationTime": False,
}
# relativeTolerance 1e-6 as Exudyn's example (1e-8 costs 15-30 % more and moves the tip
# < 3e-7 m; 1e-8 without an absolute tolerance stalls at the round-off floor from ~64
# elements on)
MANIPULATOR_SETTINGS = {
    "timeIntegration.generalizedAlpha.spectralRadius": 0.8,
    "timeIntegration.adaptiveStep": False,
    "timeIntegration.newton.useModifiedNewton": True,
    "timeIntegration.newton.relativeTolerance": 1e-6,
    "timeIntegration.newton.absoluteTolerance": 1e-5,
    "linearSolver.solverType": "EigenSparse",
    "timeIntegration.verboseMode": 0,
    "staticSolver.verboseMode": 0,
    "solution.file.write": False,
    "solution.sensors.active": True,
    "show.computationTime": False,
}
# what the Exudyn figures in RESULTS.md up to 2026-12-14 were measured with (Exudyn's
# defaults for the rest: absoluteTolerance 1e-10, EXUdense, adaptiveStep on); the
# manipulator used EigenSparse from 16 elements on. For benchmarks/exudyn_settings_check.py.
UNTUNED_SPINUP_SETTINGS = {
    "timeIntegration.generalizedAlpha.spectralRadius": 0.9,
    "timeIntegration.verboseMode": 0,
    "solution.file.write": False,
}
UNTUNED_MANIPULATOR_SETTINGS = {
    "timeIntegration.generalizedAlpha.spectralRadius": 0.8,
    "timeIntegration.newton.relativeTolerance": 1e-6,
    "timeIntegration.verboseMode": 0,
    "staticSolver.verboseMode": 0,
    "solution.file.write": False,
}


def _with_solver(settings, n_elements):
    solver = "EXUdense" if n_elements <= 4 else "EigenSparse"
    return {**settings, "linearSolver.solverType": solver}


def spinup_settings(n_elements):
    """SPINUP_SETTINGS with the linear solver for `n_elements`."""
    return _with_solver(SPINUP_SETTINGS, n_elements)


def manipulator_settings(n_elements):
    """MANIPULATOR_SETTINGS with the linear solver for `n_elements`."""
    return _with_solver(MANIPULATOR_SETTINGS, n_elements)


def apply_settings(s, settings):
    """Set the dotted `settings` on ``exu.SimulationSettings`` `s` (``linearSolver.solverType``
    by its ``exu.LinearSolverType`` name); returns `s`."""
    import exudyn as exu

    for path, value in settings.items():
        *head, leaf = path.split(".")
        obj = s
        for name in head:
            obj = getattr(obj, name)
        if leaf == "solverType" and isinstance(value, str):
            value = getattr(exu.LinearSolverType, value)
        setattr(obj, leaf, value)
    return s


def settings_text(settings):
    """`settings` as one line, for printing next to the figures."""
    return ", ".join(f"{k}={v}" for k, v in settings.items())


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


def _tip_sensor(mbs, node):
    """An internally stored position sensor on `node` (the beam's tip node)."""
    import exudyn as exu
    from exudyn.itemInterface import SensorNode

    return mbs.AddSensor(
        SensorNode(
            nodeNumber=node,
            storeInternal=True,
            writeToFile=False,
            outputVariableType=exu.OutputVariableType.Position,
        )
    )


LAST_SOLVE = {}  # solver statistics of the latest _timed_solve (steps, Newton iterations, ...)


def _timed_solve(mbs, settings):
    """``SolveDynamic`` with its wall and cpu times printed; returns the wall time [s] and
    leaves the solver's counts in LAST_SOLVE (steps taken: more than numberOfSteps when the
    adaptive step has halved it; Newton iterations; Jacobian updates)."""
    import exudyn as exu

    wall, cpu = time.perf_counter(), time.process_time()
    exu.SolveDynamic(mbs, settings, storeSolver=True)
    wall = time.perf_counter() - wall
    it = mbs.sys["dynamicSolver"].it
    LAST_SOLVE.clear()
    LAST_SOLVE.update(
        steps=int(it.currentStepIndex),
        newton_iterations=int(it.newtonStepsCount),
        jacobians=int(it.newtonJacobiCount),
    )
    print(
        f"  exudyn SolveDynamic: wall {wall:.3f} s, cpu {time.process_time() - cpu:.3f} s; "
        f"{LAST_SOLVE['steps']} steps, {LAST_SOLVE['newton_iterations']} Newton iterations, "
        f"{LAST_SOLVE['jacobians']} Jacobians"
    )
    return wall


def spin_up(n_elements=8, n_steps=4000, t1=20.0, save_dt=0.01, symbolic=True, settings=None):
    """Build and solve the flexible spin-up beam; returns (t, tip_transverse, tip_axial,
    build_s, solve_s): the tip displacement in the hub frame (as the reference CSV) and the
    wall times of building + assembling and of ``SolveDynamic``. `settings`: Exudyn's solver
    settings (default spinup_settings(n_elements))."""
    import exudyn as exu
    from exudyn.itemInterface import (
        CoordinateConstraint,
        MarkerNodeCoordinate,
        NodePoint2DSlope1,
        NodePointGround,
        ObjectANCFCable2D,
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
    sensor = _tip_sensor(mbs, nodes[-1])
    mbs.Assemble()
    s = apply_settings(
        exu.SimulationSettings(), spinup_settings(ne) if settings is None else settings
    )
    s.timeIntegration.numberOfSteps = int(n_steps)
    s.timeIntegration.endTime = float(t1)
    s.solution.sensors.writePeriod = save_dt
    t_build = time.perf_counter() - t_build
    t_solve = _timed_solve(mbs, s)
    data = np.asarray(mbs.GetSensorStoredData(sensor))
    t, x, y = data[:, 0], data[:, 1], data[:, 2]
    th = np.array([hub_angle(ti) for ti in t])
    c, sn = np.cos(th), np.sin(th)
    axial = c * x + sn * y - L
    transverse = -sn * x + c * y
    return t, transverse, axial, t_build, t_solve


MANIPULATOR = dict(
    length=3.0,
    area=0.005,
    density=3000.0,
    second_moment=1.989e-6,
    youngs_modulus=7e10,
    shear_modulus=2.7e10,
    shear_factor=0.886,  # solid circle, as the reference file
    tip_mass=30.0,
    hub_radius=0.5,
    gravity=9.81,
    omega_theta=math.pi,
    omega_beta=math.pi / 2,
    t_theta=1.0,
    t_beta=2.0,
)


def manipulator_angles(t, p=MANIPULATOR):
    """(theta(t), beta(t)) of paper eq. 4.3: rates that jump at t_theta and t_beta [rad]."""
    t = np.asarray(t, dtype=float)
    theta = p["omega_theta"] * np.maximum(t - p["t_theta"], 0.0)
    beta = p["omega_beta"] * np.maximum(t - p["t_beta"], 0.0)
    return theta, beta


def _rot_y(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def manipulator(
    n_elements=8,
    n_steps=3000,
    t1=3.0,
    save_dt=1e-3,
    symbolic=True,
    settings=None,
):
    """Build and solve the spatial manipulator of paper Sec. 4.3; returns (t, d, build_s, solve_s).

    Exudyn's 3D geometrically exact (shear-deformable) beam ``ObjectBeamGeometricallyExact`` on
    ``NodeRigidBodyRotVecLG`` nodes (section: EA, k G A with k = 0.886, G J with J = Iy + Iz,
    E Iy, E Iz; rotary inertia rho diag(J, Iy, Iz)), the 30 kg tip mass an ``ObjectMassPoint``
    on the tip node, gravity per element by ``LoadMassProportional``. The root node is
    clamped to the prescribed frame by a ``GenericJoint`` (all six axes) to a ground marker at
    the origin whose offset user function gives the translation R_Y(theta) (hub_radius, 0, 0)
    and the Tait-Bryan (xyz) angles (0, theta, beta), i.e. R_root = R_Y(theta) R_Z(beta); with
    ``symbolic`` the offsets are Exudyn symbolic user functions (C++, no Python callback per
    step), else Python callbacks. Static equilibrium (``SolveStatic``, theta = beta = 0) is the
    initial state; then generalized-alpha, fixed step, index 3, no damping. `settings`:
    Exudyn's solver settings (default manipulator_settings(n_elements): an absolute Newton
    tolerance above the residual's round-off floor, EigenSparse above 4 elements).

    d [m], shape (T, 3): (tip_y_b, tip_z_b, tip_x_b_shortening) of d = R_root^T (p_tip -
    p_root) - (L, 0, 0) as the reference CSV (R_root, p_root from the prescribed angles);
    build_s: build + assemble + static equilibrium, solve_s: ``SolveDynamic`` wall times.
    """
    import exudyn as exu
    from exudyn.itemInterface import (
        GenericJoint,
        LoadMassProportional,
        MarkerBodyMass,
        MarkerBodyRigid,
        MarkerNodeRigid,
        NodeRigidBodyRotVecLG,
        ObjectBeamGeometricallyExact,
        ObjectGround,
        ObjectMassPoint,
    )

    p = MANIPULATOR
    L, ne, R = p["length"], n_elements, p["hub_radius"]
    E, G, A, rho, Ib = (
        p["youngs_modulus"],
        p["shear_modulus"],
        p["area"],
        p["density"],
        p["second_moment"],
    )
    J = 2.0 * Ib  # torsion constant Iy + Iz
    t_build = time.perf_counter()
    SC = exu.SystemContainer()
    mbs = SC.AddSystem()
    section = exu.BeamSection()
    ksGA = p["shear_factor"] * G * A
    section.stiffnessMatrix = np.diag([E * A, ksGA, ksGA, G * J, E * Ib, E * Ib])
    section.inertia = rho * np.diag([J, Ib, Ib])
    section.massPerLength = rho * A
    gravity = [0.0, -p["gravity"], 0.0]
    nodes = [
        mbs.AddNode(NodeRigidBodyRotVecLG(referenceCoordinates=[R + L * i / ne, 0, 0, 0, 0, 0]))
        for i in range(ne + 1)
    ]
    bodies = [
        mbs.AddObject(
            ObjectBeamGeometricallyExact(
                nodeNumbers=[nodes[i], nodes[i + 1]], length=L / ne, sectionData=section
            )
        )
        for i in range(ne)
    ]
    bodies.append(mbs.AddObject(ObjectMassPoint(nodeNumber=nodes[-1], mass=p["tip_mass"])))
    for b in bodies:
        mbs.AddLoad(
            LoadMassProportional(
                markerNumber=mbs.AddMarker(MarkerBodyMass(bodyNumber=b)), loadVector=gravity
            )
        )
    # root clamp: p_root - 0 = R_Y(theta) (R, 0, 0); R_root = I RotXYZ(0, theta, beta)
    wt, wb, tt, tb = p["omega_theta"], p["omega_beta"], p["t_theta"], p["t_beta"]
    if symbolic:  # Exudyn's symbolic user functions run in C++
        esym = exu.symbolic
        from exudyn.advancedUtilities import CreateSymbolicUserFunction

        zero = esym.Real(0.0)

        def rates(t):
            return (
                esym.IfThenElse(t < tt, zero, esym.Real(wt)),
                esym.IfThenElse(t < tb, zero, esym.Real(wb)),
            )

        def offset(mbs, t, item, par):
            th = esym.IfThenElse(t < tt, zero, wt * (t - tt))
            be = esym.IfThenElse(t < tb, zero, wb * (t - tb))
            return [R * esym.cos(th), 0.0, -R * esym.sin(th), 0.0, th, be]

        def offset_t(mbs, t, item, par):
            th = esym.IfThenElse(t < tt, zero, wt * (t - tt))
            dth, dbe = rates(t)
            return [-R * esym.sin(th) * dth, 0.0, -R * esym.cos(th) * dth, 0.0, dth, dbe]

        uf, uf_t = (
            CreateSymbolicUserFunction(mbs, f, name, itemTypeName="ObjectJointGeneric")
            for f, name in ((offset, "offsetUserFunction"), (offset_t, "offsetUserFunction_t"))
        )
    else:

        def uf(mbs, t, item, par):
            (th,), (be,) = manipulator_angles([t])
            return [R * math.cos(th), 0.0, -R * math.sin(th), 0.0, th, be]

        def uf_t(mbs, t, item, par):
            (th,), _ = manipulator_angles([t])
            dth, dbe = wt * (t >= tt), wb * (t >= tb)
            return [-R * math.sin(th) * dth, 0.0, -R * math.cos(th) * dth, 0.0, dth, dbe]

    ground = mbs.AddObject(ObjectGround())
    mbs.AddObject(
        GenericJoint(
            markerNumbers=[
                mbs.AddMarker(MarkerBodyRigid(bodyNumber=ground, localPosition=[0.0, 0.0, 0.0])),
                mbs.AddMarker(MarkerNodeRigid(nodeNumber=nodes[0])),
            ],
            constrainedAxes=[1] * 6,
            offsetUserFunction=uf,
            offsetUserFunction_t=uf_t,
        )
    )
    sensor = _tip_sensor(mbs, nodes[-1])
    mbs.Assemble()
    settings = manipulator_settings(ne) if settings is None else settings
    s = apply_settings(exu.SimulationSettings(), settings)
    s.solution.sensors.writePeriod = save_dt
    exu.SolveStatic(mbs, s)  # load step time 0..1: theta = beta = 0
    mbs.systemData.SetODE2Coordinates(
        mbs.systemData.GetODE2Coordinates(), configuration=exu.ConfigurationType.Initial
    )
    s.timeIntegration.numberOfSteps = int(n_steps)
    s.timeIntegration.endTime = float(t1)
    t_build = time.perf_counter() - t_build
    t_solve = _timed_solve(mbs, s)
    data = np.asarray(mbs.GetSensorStoredData(sensor))
    t, pos = data[:, 0], data[:, 1:4]
    theta, beta = manipulator_angles(t)
    d = np.empty_like(pos)
    for k, (th, be) in enumerate(zip(theta, beta)):
        R_root = _rot_y(th) @ _rot_z(be)
        d[k] = R_root.T @ (pos[k] - _rot_y(th) @ np.array([R, 0.0, 0.0])) - (L, 0.0, 0.0)
    return t, np.stack([d[:, 1], d[:, 2], -d[:, 0]], axis=1), t_build, t_solve


def _manipulator_table(configs):
    """Solve time and tip error against spatial_manipulator.csv for (elements, steps) pairs."""
    import jflex

    ref = np.genfromtxt(
        jflex.examples.reference_dir() / "spatial_manipulator.csv", delimiter=",", names=True
    )
    rows = []
    for ne, ns in configs:
        t, d, tb, ts = manipulator(n_elements=ne, n_steps=ns)
        err = [
            np.interp(ref["t"], t, d[:, j]) - ref[k] for j, k in enumerate(("tip_y_b", "tip_z_b"))
        ]
        rows.append((ne, ns, tb, ts, d[0, 0], *(np.max(np.abs(e)) for e in err)))
        rows[-1] += tuple(np.sqrt(np.mean(e**2)) for e in err)
    print(f"reference static sag {ref['tip_y_b'][0]:.7f} m")
    print("elements  steps  build s  solve s  static sag m  max err y  max err z  rmse y    rmse z")
    for ne, ns, tb, ts, sag, ey, ez, ry, rz in rows:
        print(
            f"{ne:8d} {ns:6d} {tb:8.3f} {ts:8.3f} {sag:13.7f} "
            f"{ey:10.2e} {ez:10.2e} {ry:9.2e} {rz:9.2e}"
        )


if __name__ == "__main__":
    import sys

    if "--manipulator" in sys.argv:
        short = "--short" in sys.argv
        elements = (4, 8) if short else (4, 8, 16, 32)
        steps = (1500, 3000) if short else (1500, 3000, 6000)
        _manipulator_table([(ne, ns) for ne in elements for ns in steps])
        sys.exit()

    import jflex

    ref = np.genfromtxt(
        jflex.examples.reference_dir() / "spinup_flexible.csv", delimiter=",", names=True
    )

    kw = dict(n_steps=400, t1=2.0) if "--short" in sys.argv else {}
    t, v, u, tb, ts = spin_up(symbolic="--python" not in sys.argv, **kw)
    ref = {k: ref[k][ref["t"] <= t[-1] + 1e-9] for k in ("t", "tip_transverse")}
    vi = np.interp(ref["t"], t, v)
    print(
        f"build {tb:.3f} s, solve {ts:.3f} s, peak {v.min():.5f} m, "
        f"max err {np.max(np.abs(vi - ref['tip_transverse'])):.2e} m"
    )
