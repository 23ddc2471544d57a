"""Exudyn's yardstick tuned against its defaults (issue 17): same models, same steps.

    python benchmarks/exudyn_settings_check.py [--repeats 3] [--spinup 4:2000 8:4000]
                                               [--manipulator 2:1500 8:1500 32:3000]
                                               [--ablate]

For each "elements:steps" config of the spin-up beam and of the spatial manipulator it runs
Exudyn (benchmarks/exudyn_models.py) with the tuned settings of the benchmark
(SPINUP_SETTINGS, MANIPULATOR_SETTINGS) and with the settings RESULTS.md was measured with
(UNTUNED_*: Exudyn's defaults for Newton's absolute tolerance, the dense solver and the
adaptive step), and prints the settings, the ``SolveDynamic`` wall time (median of
--repeats), the steps actually taken, Newton iterations and Jacobian updates, the tip peak,
the largest difference between the two trajectories and the error against the reference.
--ablate also runs the tuned settings with one change at a time reverted (which one matters).
Exudyn only (no jflex compilation): about a minute on one core.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import exudyn_models as em  # noqa: E402

warnings.filterwarnings("ignore", category=DeprecationWarning)


def _reference(name):
    import jflex

    return np.genfromtxt(jflex.examples.reference_dir() / name, delimiter=",", names=True)


def run_spinup(ne, ns, settings, repeats):
    """Median solve wall time, solver counts and the tip transverse history."""
    walls = []
    for _ in range(repeats):
        t, v, _, _, w = em.spin_up(n_elements=ne, n_steps=ns, settings=settings)
        walls.append(w)
    return statistics.median(walls), dict(em.LAST_SOLVE), t, v


def run_manipulator(ne, ns, settings, repeats):
    walls = []
    for _ in range(repeats):
        t, d, _, w = em.manipulator(n_elements=ne, n_steps=ns, settings=settings)
        walls.append(w)
    return statistics.median(walls), dict(em.LAST_SOLVE), t, d


def _row(case, label, wall, stats, peak, diff, err):
    return (
        f"{case:<20} {label:<30} {wall:8.3f} {stats['steps']:7d} {stats['newton_iterations']:8d}"
        f" {stats['jacobians']:7d} {peak:11.6f} {diff:9.1e} {err:9.2e}"
    )


HEADER = (
    f"{'case':<20} {'settings':<30} {'solve s':>8} {'steps':>7} {'Newton':>8} {'Jacob.':>7}"
    f" {'peak m':>11} {'|d-tuned|':>9} {'max err':>9}"
)


ABLATIONS = {  # the tuned settings with one change reverted
    "spinup": [
        (
            "absTol 1e-10, adaptive",
            {
                "timeIntegration.newton.absoluteTolerance": 1e-10,
                "timeIntegration.adaptiveStep": True,
            },
        ),
        ("other linear solver", None),
        ("no Jacobian per step", {"timeIntegration.newton.modifiedNewtonJacUpdatePerStep": False}),
    ],
    "manipulator": [
        ("other linear solver", None),
        ("relTol 1e-8", {"timeIntegration.newton.relativeTolerance": 1e-8}),
    ],
}


def _ablate(tuned, change):
    """`tuned` with `change` applied (None: the other one of EXUdense and EigenSparse)."""
    if change is None:
        other = {"EXUdense": "EigenSparse", "EigenSparse": "EXUdense"}
        change = {"linearSolver.solverType": other[tuned["linearSolver.solverType"]]}
    return {**tuned, **change}


def untuned_manipulator(ne):
    """The settings RESULTS.md's manipulator runs used: EigenSparse from 16 elements on."""
    st = dict(em.UNTUNED_MANIPULATOR_SETTINGS)
    if ne >= 16:
        st["linearSolver.solverType"] = "EigenSparse"
    return st


def main(argv=None):
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--spinup", nargs="*", default=["4:2000", "8:4000"])
    p.add_argument("--manipulator", nargs="*", default=["2:1500", "8:1500", "32:3000"])
    p.add_argument("--ablate", action="store_true", help="revert one tuned setting at a time")
    a = p.parse_args(argv)

    import exudyn

    print(f"exudyn {exudyn.__version__}; SolveDynamic wall times, median of {a.repeats}")
    for name in ("SPINUP_SETTINGS", "UNTUNED_SPINUP_SETTINGS"):
        print(f"{name}: {em.settings_text(getattr(em, name))}")
    for name in ("MANIPULATOR_SETTINGS", "UNTUNED_MANIPULATOR_SETTINGS"):
        print(f"{name}: {em.settings_text(getattr(em, name))}")
    print(
        "tuned: linearSolver.solverType=EXUdense up to 4 elements (spinup_settings,"
        " manipulator_settings); untuned manipulator: EigenSparse from 16 elements on"
    )
    if a.ablate:
        for case, rows in ABLATIONS.items():
            for k, o in rows:
                text = "EXUdense <-> EigenSparse" if o is None else em.settings_text(o)
                print(f"ablation {case} '{k}': {text}")
    print(
        "unset fields are Exudyn's defaults (absoluteTolerance 1e-10, relativeTolerance 1e-8,"
        " EXUdense, adaptiveStep True, useModifiedNewton True)\n"
        "peak: spin-up min tip transverse deflection; manipulator max |d|. |d-tuned|: max over"
        " time of the difference to the tuned run. max err: against the reference CSV\n"
    )
    rows = []
    ref = _reference("spinup_flexible.csv")
    for cfg in a.spinup:
        ne, ns = (int(x) for x in cfg.split(":"))
        tuned = em.spinup_settings(ne)
        variants = [("tuned", tuned), ("untuned (RESULTS.md)", em.UNTUNED_SPINUP_SETTINGS)]
        if a.ablate:
            variants += [(f"tuned, {k}", _ablate(tuned, o)) for k, o in ABLATIONS["spinup"]]
        base = None
        for label, st in variants:
            wall, stats, t, v = run_spinup(ne, ns, st, a.repeats)
            base = (t, v) if base is None else base
            diff = np.max(np.abs(np.interp(base[0], t, v) - base[1]))
            err = np.max(np.abs(np.interp(ref["t"], t, v) - ref["tip_transverse"]))
            rows.append(_row(f"spin-up {ne} el. {ns}", label, wall, stats, v.min(), diff, err))
    ref = _reference("spatial_manipulator.csv")
    for cfg in a.manipulator:
        ne, ns = (int(x) for x in cfg.split(":"))
        variants = [
            ("tuned", em.manipulator_settings(ne)),
            ("untuned (RESULTS.md)", untuned_manipulator(ne)),
        ]
        if a.ablate:
            variants += [
                (f"tuned, {k}", _ablate(em.manipulator_settings(ne), o))
                for k, o in ABLATIONS["manipulator"]
            ]
        base = None
        for label, st in variants:
            wall, stats, t, d = run_manipulator(ne, ns, st, a.repeats)
            base = (t, d) if base is None else base
            diff = max(
                np.max(np.abs(np.interp(base[0], t, d[:, j]) - base[1][:, j])) for j in range(3)
            )
            err = max(
                np.max(np.abs(np.interp(ref["t"], t, d[:, j]) - ref[k]))
                for j, k in enumerate(("tip_y_b", "tip_z_b"))
            )
            peak = np.max(np.linalg.norm(d, axis=1))
            rows.append(
                _row(
                    f"manipulator {ne} el. {ns}",
                    label,
                    wall,
                    stats,
                    peak,
                    diff,
                    err,
                )
            )
    print(HEADER)
    print("\n".join(rows))


if __name__ == "__main__":
    main()
