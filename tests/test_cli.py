"""The command line (`jflex run`, `jflex sweep`, `jflex list`, `jflex reproduce`) and its
result files.

Simulations are tiny (spin-up beam, 1 element, 0.5 s): one `run` with every output and one
`sweep` in subprocesses through the console script, the others in this process sharing one
compilation (same model structure and save times; only traced parameter values differ).
Error paths fail before anything is compiled."""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import CountCompiles

from jflex import cli, geometry, runner
from jflex import reproduce as rp
from jflex import results as R
from jflex.examples import get_example

TINY = ["--elements", "1", "--t1", "0.5"]
# spins the 1-element beam up so fast that it leaves the small-deformation range at ~0.08 s
DIVERGING = ["--set", "omega_s=200", "--set", "T_s=0.3"]


def _jflex_cmd():
    exe = shutil.which("jflex")
    return [exe] if exe else [sys.executable, "-m", "jflex.cli"]


def _run_jflex(argv):
    """The console script in a subprocess, importing this checkout's jflex (first on
    PYTHONPATH: the script may belong to another install, or to none)."""
    root = str(Path(__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([root, os.environ.get("PYTHONPATH", "")])}
    return subprocess.run(
        [*_jflex_cmd(), *argv], capture_output=True, text=True, timeout=600, env=env
    )


# ---------------------------------------------------------------------------------------
# argument handling (no simulation)


@pytest.mark.parametrize(
    "argv",
    [["--help"], ["run", "--help"], ["sweep", "--help"], ["list", "-h"], ["reproduce", "--help"]],
)
def test_help(argv, capsys):
    assert cli.main(argv) == 0
    out = capsys.readouterr().out
    assert "usage: jflex" in out


def test_no_command_is_usage_error(capsys):
    assert cli.main([]) == 2


def test_list_prints_parameters_units_defaults(capsys):
    assert cli.main(["list"]) == 0
    out = capsys.readouterr().out
    for name in ("spin-up", "spin-up-stiff", "spatial-manipulator"):
        assert f"{name}:" in out
    assert "youngs_modulus" in out and "[Pa]" in out and "7e+10" in out
    assert "tip_mass" in out and "[kg]" in out
    assert "outputs: t [s], tip_transverse [m], tip_axial [m]" in out
    assert cli.main(["list", "spin-up-stiff"]) == 0
    out = capsys.readouterr().out
    assert "spatial-manipulator" not in out
    assert "length" in out and "3 [m]" in out


@pytest.mark.parametrize(
    "argv, expected",
    [
        (["run", "spin-upp"], "did you mean 'spin-up'"),
        (["list", "manipulator-spatial"], "unknown example"),
        (["run", "spin-up", "--set", "lenght=3"], "did you mean 'length'"),
        (["run", "spin-up", "--set", "omega_s=fast"], "expects a number"),
        (["run", "spin-up", "--set", "rotary_inertia=3"], "expects true or false"),
        (["run", "spin-up", "--set", "n_elements=2.5"], "expects an integer"),
        (["run", "spin-up", "--set", "length=-1", "--elements", "1"], "length"),
        (
            ["run", "spin-up", "--set", "density=0", "--elements", "1"],
            "parameter density must be finite and positive",
        ),
        (["run", "spin-up", "--set", "length"], "expected name=value"),
        (
            ["run", "spin-up-stiff", "--elements", "1", "--t1", "0.5", "--set", "tip_mass=-5"],
            "parameter tip_mass must be finite and >= 0, got -5.0",
        ),
        (["run", "spin-up-stiff", "--set", "T_s=-1"], "parameter T_s must be finite and positive"),
        (["run", "spin-up", "--set", "damping_mass=nan"], "parameter damping_mass must be finite"),
        (["run", "spin-up", "--set", "gravity=inf"], "parameter gravity must be finite"),
        (["run", "slider-crank", "--set", "poisson=0.5"], "poisson must be a Poisson's ratio"),
        (["run", "spin-up", "--t1", "1e9"], "raise the save spacing (dt, --dt)"),
        (["run", "spin-up", "--dt", "5e-324"], "save times (more than 1e+07"),
        (["run", "spin-up", "--t1", "1e300", "--dt", "1e-10"], "save times (more than 1e+07"),
        (
            ["run", "spin-up", "--set", "n_elements=inf"],
            "'n_elements' of 'spin-up' expects an integer",
        ),
        (
            ["run", "spin-up", "--set", "n_elements=nan"],
            "'n_elements' of 'spin-up' expects an integer",
        ),
        (["sweep", "spin-up", "--set", "n_elements=1,inf"], "expects an integer, got inf"),
        (["sweep", "spin-up", "--set", "omega_s=4,nan"], "omega_s must be finite, got nan"),
        (["sweep", "spin-up", "--set", "omega_s=4,5", "--set", "T_s=0"], "T_s must be finite and"),
        (["run", "spin-up", "--elements", "0"], "--elements"),
        (["run", "spin-up", "--formulation", "quadratic"], "invalid choice"),
        (["run", "spin-up", "--t1", "-1"], "positive"),
        (["run", "spin-up", "--set", "n_elements=2", "--elements", "3"], "contradicts"),
        (["run", "spin-up", "--solver", "explicit", "--method", "kvaerno5"], "unknown explicit"),
        (["run", "spin-up", "--animate", "avi"], "invalid choice"),
        (["run", "spin-up", "--solver", "implicit", "--step", "1e-3"], "option of the generalized"),
        (["run", "spin-up", "--solver", "generalized-alpha", "--step", "0"], "--step"),
        (
            ["sweep", "spin-up", "--set", "omega_s=1,2", "--solver", "implicit", "--step", "1e-3"],
            "option of the generalized",
        ),
        (["run", "spin-up", "--deformation-scale", "-1"], ">= 0"),
        (["frobnicate"], "invalid choice"),
        (["sweep", "spin-upp", "--set", "omega_s=4:6:3"], "did you mean 'spin-up'"),
        (["sweep", "spin-up", "--set", "omega=4:6:3"], "did you mean 'omega_s'"),
        (["sweep", "spin-up", "--set", "omega_s=4:6"], "expected start:stop:count"),
        (["sweep", "spin-up", "--set", "omega_s=4:6:0"], "integer >= 1"),
        (["sweep", "spin-up", "--set", "omega_s=a:6:3"], "must be numbers"),
        (["sweep", "spin-up", "--set", "omega_s=4,"], "empty item"),
        (["sweep", "spin-up", "--set", "omega_s=4"], "nothing to sweep"),
        (["sweep", "spin-up", "--set", "formulation=linear,nonlinear"], "takes numbers"),
        (["sweep", "spin-up", "--set", "n_elements=1:2:3"], "expects an integer"),
        (["sweep", "spin-up", "--set", "omega_s=4:6:3", "--set", "T_s=1,2", "--zip"], "--zip"),
        (["sweep", "spin-up", "--set", "omega_s=1,2", "--outputs", "tip_trans"], "tip_transverse"),
        (
            ["sweep", "spin-up", "--set", "omega_s=1,2", "--elements", "1", "--set", "length=-1,1"],
            "variant 0 (omega_s = 1, length = -1)",
        ),
        (["sweep", "spin-up", "--set", "omega_s=1,2", "--batch-size", "0"], "--batch-size"),
    ],
)
def test_bad_arguments_exit_2(argv, expected, capsys, tmp_path):
    """Each bad request exits 2 with the culprit named, before anything is compiled or
    written."""
    with_out = argv[0] in ("run", "sweep")
    assert cli.main([*argv, "--out", str(tmp_path)] if with_out else argv) == 2
    err = capsys.readouterr().err
    assert expected in err
    assert not list(tmp_path.iterdir())  # nothing written


def test_bad_value_names_the_field(capsys, tmp_path):
    assert cli.main(["run", "spin-up", "--set", "length=-1", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "length must be finite and positive" in err and "-1" in err


# ---------------------------------------------------------------------------------------
# helpers


def test_parse_value():
    assert runner.parse_value("3") == 3 and isinstance(runner.parse_value("3"), int)
    assert runner.parse_value("1e-3") == 1e-3
    assert runner.parse_value("True") is True and runner.parse_value("no") is False
    assert runner.parse_value("none") is None
    assert runner.parse_value("linear") == "linear"
    assert runner.parse_value("pi") == pytest.approx(math.pi)


def test_reference_applies_only_for_default_physics():
    ex = get_example("spin-up")
    assert runner.reference_applies(ex, {})
    assert runner.reference_applies(ex, {"n_elements": 2, "formulation": "linear"})
    assert runner.reference_applies(ex, {"length": 10.0, "omega_s": 6})  # equal to the defaults
    assert not runner.reference_applies(ex, {"length": 9.0})
    assert not runner.reference_applies(ex, {"second_moment_z": 1e-7})
    _, over = runner.resolve_parameters(ex, {"length": 10, "rotary_inertia": False})
    assert over == {"length": 10.0, "rotary_inertia": False}
    assert isinstance(over["length"], float)


def test_save_times():
    ts = runner.save_times(0.5, 0.01)
    assert ts.size == 51 and ts[0] == 0.0 and ts[-1] == 0.5
    assert np.allclose(np.diff(ts), 0.01)
    ts = runner.save_times(0.25, 0.1)
    assert np.allclose(ts, [0.0, 0.1, 0.2, 0.25])
    with pytest.raises(ValueError):
        runner.save_times(1.0, 0.0)


def test_csv_roundtrip_and_compare(tmp_path):
    t = np.linspace(0.0, 1.0, 11)
    cols = {"t": t, "a": np.sin(t), "b": -(t**2)}
    p = R.write_csv(tmp_path / "x.csv", cols, {"t": "s", "a": "m", "b": "rad"}, notes=["hello"])
    lines = p.read_text().splitlines()
    assert lines[0] == "# t [s], a [m], b [rad]"
    assert lines[1] == "# hello"
    assert lines[2] == "t,a,b"
    back = R.read_csv(p)
    assert list(back) == ["t", "a", "b"] and np.allclose(back["b"], cols["b"])
    assert R.read_csv_units(p) == {"t": "s", "a": "m", "b": "rad"}
    assert np.allclose(np.loadtxt(p, delimiter=",", skiprows=3), np.stack(list(cols.values()), 1))

    # reference: finer grid, b offset by 0.1 -> RMSE = max error = 0.1 exactly
    tr = np.linspace(0.0, 2.0, 201)
    ref = {"t": tr, "a": np.sin(tr), "b": -(tr**2) + 0.1}
    c = R.compare(cols, ref)
    assert c["n_points"] == 11 and c["t_end"] == 1.0
    assert c["columns"]["a"]["rmse"] < 1e-4
    mb = c["columns"]["b"]
    assert mb["rmse"] == pytest.approx(0.1) and mb["max_error"] == pytest.approx(0.1)
    assert mb["peak"] == pytest.approx(-1.0) and mb["t_peak"] == 1.0
    # reference peak over the compared window only (t <= 1), from its own samples
    assert mb["ref_peak"] == pytest.approx(-0.9) and mb["t_ref_peak"] == pytest.approx(1.0)

    # a failed run: rows past the failure are non-finite and are not compared
    cols["a"][6:] = np.inf
    assert R.valid_rows(cols) == 6
    c = R.compare(cols, ref)
    assert c["n_points"] == 6 and c["t_end"] == pytest.approx(0.5)
    assert math.isfinite(c["columns"]["a"]["rmse"])


def test_json_handles_numpy(tmp_path):
    p = R.write_json(tmp_path / "s.json", {"a": np.float64(1.5), "b": np.arange(3), "c": math.nan})
    assert json.loads(p.read_text()) == {"a": 1.5, "b": [0, 1, 2], "c": None}


# ---------------------------------------------------------------------------------------
# runs


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """`jflex run` through the installed command with every output (fresh process)."""
    out = tmp_path_factory.mktemp("run")
    proc = _run_jflex(["run", "spin-up", *TINY, "--animate", "--vtk", "--out", str(out)])
    return out, proc


def test_run_console_script(run_dir):
    """The installed `jflex` command end to end: CSV, JSON, NPZ, PNG."""
    out, proc = run_dir
    assert proc.returncode == 0, proc.stderr
    for ext in ("csv", "png", "json", "npz", "gif", "pvd"):
        assert (out / f"spin-up.{ext}").is_file()
    lines = (out / "spin-up.csv").read_text().splitlines()
    assert lines[0] == "# t [s], tip_transverse [m], tip_axial [m]"
    assert lines[1] == "t,tip_transverse,tip_axial"
    data = R.read_csv(out / "spin-up.csv")
    assert list(data) == ["t", "tip_transverse", "tip_axial"]
    assert data["t"].size == 51 and data["t"][-1] == pytest.approx(0.5)
    # the tip lags the hub: v < 0, about -1.8 mm at 0.5 s (reference -1.815 mm)
    assert -2.5e-3 < data["tip_transverse"][-1] < -1.2e-3
    s = json.loads((out / "spin-up.json").read_text())
    assert s["result"]["ok"] and s["parameters"]["n_elements"] == 1
    assert s["parameters"]["length"] == 10.0 and s["overrides"] == {"n_elements": 1}
    # the example's default: generalized-alpha with its own 10 ms step
    assert s["solver"]["method"] == "generalized-alpha rho_inf 0.8, h 0.01 s"
    assert s["stats"]["num_steps"] == 50
    assert s["timings"]["simulate_s"] > 0
    assert s["timings"]["trace_ahead_s"] > 0  # the time loop, traced before the start
    m = s["comparison"]["columns"]["tip_transverse"]
    assert s["reference"] == "spinup_flexible.csv" and m["rmse"] < 1e-4
    with np.load(out / "spin-up.npz") as z:
        assert z["q"].shape[0] == 51 and "out_tip_axial" in z
    assert "vs reference spinup_flexible.csv" in proc.stdout
    assert "tip_transverse: peak" in proc.stdout
    assert re.search(r"time: total [0-9.]+ s: tracing the time loop [0-9.]+ s", proc.stdout)
    assert "simulating" in proc.stderr


def test_run_animation_and_vtk(run_dir):
    """The GIF has a frame per saved time; the .pvd lists a .vtu per saved time with its
    time, and every .vtu read back with meshio holds the geometry of the saved state."""
    out, proc = run_dir
    assert proc.returncode == 0, proc.stderr
    from PIL import Image

    with Image.open(out / "spin-up.gif") as im:
        assert im.n_frames == 51 and im.size[0] > 100
    import meshio

    with np.load(out / "spin-up.npz") as z:
        ts, q = z["ts"], z["q"]
    pvd = (out / "spin-up.pvd").read_text()
    entries = re.findall(r'timestep="([^"]+)" part="0" file="([^"]+)"', pvd)
    assert len(entries) == 51
    np.testing.assert_array_equal([float(t) for t, _ in entries], ts)
    model = get_example("spin-up").build(n_elements=1)
    g = geometry.frames(model, ts, q)
    n_beam = geometry.centerline_fractions(model.body("beam").beam).size
    for k in (0, 25, 50):
        m = meshio.read(out / entries[k][1])
        np.testing.assert_allclose(m.points[:n_beam], g.beams["beam"][k], rtol=0, atol=1e-12)
        np.testing.assert_allclose(m.points[n_beam], g.bodies["hub"][k], atol=1e-12)
        cells = {c.type: c.data for c in m.cells}
        assert cells["line"].shape == (n_beam - 1, 2) and cells["vertex"].tolist() == [[n_beam]]
        np.testing.assert_allclose(m.point_data["deflection"][:n_beam], g.deflection["beam"][k])
        assert m.point_data["body"].tolist() == [0] * n_beam + [1]
    # the last sample is the tip: its deflection in the hub frame is the saved output
    with np.load(out / "spin-up.npz") as z:
        v_tip = z["out_tip_transverse"]
    tip = g.beams["beam"][:, -1]
    A = g.axes["hub"]
    rel = np.einsum("tji,tj->ti", A, tip - g.bodies["hub"])
    np.testing.assert_allclose(rel[:, 1], v_tip, rtol=0, atol=1e-15)


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory):
    """`jflex sweep` through the installed command: 3 zipped variants in one vmapped batch,
    the last one diverging (the DIVERGING spin-up)."""
    out = tmp_path_factory.mktemp("sweep")
    argv = ["sweep", "spin-up", "--set", "omega_s=5,6,200", "--set", "T_s=15,15,0.3", "--zip"]
    argv += ["--set", "hub_radius=0", *TINY]
    proc = _run_jflex([*argv, "--out", str(out)])
    return out, proc


OMEGAS, T_SS = (5.0, 6.0, 200.0), (15.0, 15.0, 0.3)


def test_sweep_console_script_files(sweep_dir):
    out, proc = sweep_dir
    assert proc.returncode == 1, proc.stderr  # a variant failed
    assert "3 variants in 1 structure group, 1 batch" in proc.stderr
    assert "1 of 3 variants failed (2)" in proc.stderr
    assert "[1] omega_s=6, T_s=15: ok, peak tip_transverse" in proc.stdout
    assert "[2] omega_s=200, T_s=0.3: FAILED at t = 0.0" in proc.stdout
    for i in range(3):
        p = out / f"spin-up-sweep-{i:03d}.csv"
        lines = p.read_text().splitlines()
        assert lines[0] == "# t [s], tip_transverse [m], tip_axial [m]"
        assert lines[1] == (
            f"# variant {i} of spin-up sweep: omega_s = {OMEGAS[i]:g} rad/s, T_s = {T_SS[i]:g} s"
        )
        n = R.read_csv(p)["t"].size
        assert n == 51 if i < 2 else 1 < n < 51
    assert (out / "spin-up-sweep-002.csv").read_text().splitlines()[2].startswith("# partial")
    idx = out / "spin-up-sweep-variants.csv"
    assert R.read_csv_units(idx)["omega_s"] == "rad/s"
    table = R.read_csv(idx)
    np.testing.assert_array_equal(table["omega_s"], OMEGAS)
    np.testing.assert_array_equal(table["ok"], [1, 1, 0])
    s = json.loads((out / "spin-up-sweep.json").read_text())
    assert s["n_variants"] == 3 and s["n_ok"] == 2 and s["mode"] == "zip"
    assert s["fixed"] == {"hub_radius": 0, "n_elements": 1}
    assert [v["swept"] for v in s["variants"]] == [
        {"omega_s": w, "T_s": t} for w, t in zip(OMEGAS, T_SS)
    ]
    assert s["variants"][2]["result"] == "deformation_limit"
    assert "simulation failed at t = " in s["variants"][2]["error"]
    assert (out / "spin-up-sweep.png").is_file()
    with np.load(out / "spin-up-sweep.npz") as z:
        assert z["out_tip_transverse"].shape == (3, 51)
        np.testing.assert_array_equal(z["param_T_s"], T_SS)
        np.testing.assert_array_equal(table["t_end"], z["t_end"])
        # peaks of the index are those of the stacked outputs
        np.testing.assert_allclose(
            table["peak_tip_transverse"][:2], z["out_tip_transverse"][:2, -1], rtol=1e-15
        )


def test_sweep_equals_single_runs(sweep_dir, run_dir):
    """Each vmapped variant equals its own run (in this process, and the `run` command's)
    to round-off, the failing one up to the same stopping time."""
    out, proc = sweep_dir
    assert proc.returncode == 1, proc.stderr
    with np.load(out / "spin-up-sweep.npz") as z:
        batch = {k: z[f"out_{k}"] for k in ("tip_transverse", "tip_axial")}
        t_end = z["t_end"]
    for i, (w, ts) in enumerate(zip(OMEGAS, T_SS)):
        res = runner.run_example(
            "spin-up", {"n_elements": 1, "omega_s": w, "T_s": ts}, t1=0.5, out=None
        )
        assert res.ok == (i < 2)
        # The diverging variant stops at the end of the step in which its deflection passed
        # the limit; there the steps shrink fast and follow round-off differences between
        # the batched and the single implicit solves, so only its stop time is looser.
        assert t_end[i] == pytest.approx(res.t_end, rel=1e-12 if res.ok else 1e-5)
        for k, x in batch.items():
            n = res.columns[k].size
            assert np.all(np.isfinite(x[i, :n])) and not np.any(np.isfinite(x[i, n:]))
            scale = np.max(np.abs(res.columns[k]))
            err = np.max(np.abs(x[i, :n] - res.columns[k])) / scale
            print(f"variant {i} {k}: max |batch - single| / peak = {err:.2e}")
            assert err <= 1e-12
    with np.load(run_dir[0] / "spin-up.npz") as z:
        np.testing.assert_allclose(batch["tip_transverse"][1], z["out_tip_transverse"], atol=1e-15)


def test_run_other_parameters_have_no_reference(tmp_path, capsys):
    out = tmp_path / "o"
    argv = ["run", "spin-up", *TINY, "--set", "omega_s=5.5", "--no-plot", "--out", str(out)]
    assert cli.main(argv) == 0
    assert "no reference for these parameters" in capsys.readouterr().out
    assert (out / "spin-up.csv").is_file() and not (out / "spin-up.png").exists()
    s = json.loads((out / "spin-up.json").read_text())
    assert s["comparison"] is None and s["reference_note"] == "no reference for these parameters"
    assert s["parameters"]["omega_s"] == 5.5


def test_run_failure_exit_1_partial_results(tmp_path, capsys):
    out = tmp_path / "f"
    assert cli.main(["run", "spin-up", *TINY, *DIVERGING, "--out", str(out)]) == 1
    cap = capsys.readouterr()
    assert "simulation failed at t = " in cap.err
    assert "FAILED" in cap.out
    lines = (out / "spin-up.csv").read_text().splitlines()
    assert lines[0].startswith("# t [s]") and lines[1].startswith("# partial")
    data = R.read_csv(out / "spin-up.csv")
    s = json.loads((out / "spin-up.json").read_text())
    t_end = s["result"]["t_end"]
    assert not s["result"]["ok"] and s["result"]["name"] == "deformation_limit"
    assert 0.0 < t_end < 0.5
    assert 1 < data["t"].size < 51 and data["t"][-1] <= t_end
    assert np.all(np.isfinite(data["tip_transverse"]))
    assert (out / "spin-up.png").is_file()


def test_reproduce_with_tiny_cases(tmp_path, capsys, monkeypatch):
    cases = (
        rp.Case("tiny", "spin-up", {"n_elements": 1}, t1=0.5, primary="tip_transverse"),
        rp.Case(
            "tiny-diverging",
            "spin-up",
            {"n_elements": 1, "omega_s": 200.0, "T_s": 0.3},
            t1=0.5,
            expect_failure=True,
        ),
    )
    monkeypatch.setattr(rp, "CASES", cases)
    out = tmp_path / "r"
    assert cli.main(["reproduce", "--out", str(out)]) == 0
    cap = capsys.readouterr()
    assert "[1/2] tiny" in cap.err and "[2/2] tiny-diverging" in cap.err
    assert "| case | elements | formulation | status |" in cap.out
    report = (out / "REPORT.md").read_text()
    assert "| tiny | 1 | nonlinear | ok |" in report
    assert "diverged at t = 0.0" in report and "(expected)" in report
    assert "no reference for these parameters" in report
    assert "All cases behaved as expected." in report
    for stem in ("tiny", "tiny-diverging"):
        for ext in ("csv", "json", "png"):
            assert (out / f"{stem}.{ext}").is_file()
    assert (out / "compare-spin-up.png").is_file()

    # a case that does not behave as expected makes the exit code 1
    done = rp.reproduce(
        out=tmp_path / "r2",
        cases=cases[:1]
        + (rp.Case("tiny-should-fail", "spin-up", {"n_elements": 1}, t1=0.5, expect_failure=True),),
        plot=False,
    )
    assert [cr.as_expected for cr in done] == [True, False]
    assert "expected to diverge!" in done[1].status
    # a broken case is reported and the others still run
    done = rp.reproduce(
        out=tmp_path / "r3", cases=(rp.Case("broken", "spin-up", {"length": -1.0}),), plot=False
    )
    assert done[0].run is None and "length" in done[0].status
    assert "broken" in (tmp_path / "r3" / "REPORT.md").read_text()


@pytest.mark.parametrize(
    "command", [["run", "spin-up"], ["sweep", "spin-up", "--set", "omega_s=1,2"]]
)
def test_unusable_output_folders_exit_2_before_compiling(command, capsys, tmp_path, monkeypatch):
    a_file = tmp_path / "results.txt"
    a_file.write_text("not a folder")
    with CountCompiles() as compiles:
        _bad_output_folders(command, capsys, tmp_path, monkeypatch, a_file)
    assert compiles.count == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.txt"]


def _bad_output_folders(command, capsys, tmp_path, monkeypatch, a_file):
    assert cli.main([*command, "--out", str(a_file)]) == 2
    assert "is an existing file, not a folder" in capsys.readouterr().err
    assert cli.main([*command, "--out", str(a_file / "sub")]) == 2
    assert f"{str(a_file)!r} is a file" in capsys.readouterr().err

    def read_only(*args, **kwargs):  # root may write anywhere: stand in for a read-only folder
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr("jflex.results.tempfile.TemporaryFile", read_only)
    assert cli.main([*command, "--out", str(tmp_path / "new")]) == 2
    err = capsys.readouterr().err
    assert "cannot write to the output folder" in err and "Permission denied" in err


def test_a_run_into_a_folder_with_results_says_it_replaces_them(capsys, tmp_path):
    args = [
        "run",
        "spin-up",
        "--elements",
        "1",
        "--t1",
        "0.02",
        "--no-plot",
        "--out",
        str(tmp_path),
    ]
    assert cli.main(args) == 0
    assert "replacing" not in capsys.readouterr().err
    assert cli.main(args) == 0
    err = capsys.readouterr().err
    assert (
        f"{tmp_path}: replacing 3 earlier result files (spin-up.csv, spin-up.json, spin-up.npz)"
        in err
    )


def test_running_out_of_memory_is_a_clear_error():
    """XLA's RESOURCE_EXHAUSTED (here raised by a stand-in, as a 1000-element implicit run
    did after its compile) becomes a SimulationError with the model's size and what to
    change; other runtime errors pass unchanged."""
    import jax

    from jflex import SimulationError
    from jflex.examples import spin_up_beam
    from jflex.runner import out_of_memory_as_error

    model = spin_up_beam(n_elements=3)
    with pytest.raises(SimulationError) as info:
        with out_of_memory_as_error(model, "the simulation"):
            raise jax.errors.JaxRuntimeError(
                "RESOURCE_EXHAUSTED: Out of memory allocating 24788551281872 bytes."
            )
    msg = str(info.value)
    assert "the simulation ran out of memory (one buffer of 2.31e+04 GiB)" in msg
    assert f"{model.n_coords} coordinates (3 beam elements)" in msg
    assert "--solver generalized-alpha" in msg
    with pytest.raises(jax.errors.JaxRuntimeError, match="INTERNAL"):
        with out_of_memory_as_error(model, "the simulation"):
            raise jax.errors.JaxRuntimeError("INTERNAL: something else")


def test_a_warning_is_one_line_of_the_report(tmp_path):
    """Issue 19: a softer spin-up beam on one frame deflects past the single frame's range
    (18.5 % of its length): the run warns once, as one line of its report ("warning
    (Category): message", no source location), naming the body and the frames advice."""
    r = _run_jflex(
        [
            "run",
            "spin-up",
            "--set",
            "n_elements=1",
            "--set",
            "youngs_modulus=2e10",
            "--t1",
            "6",
            "--out",
            str(tmp_path),
        ]
    )
    assert r.returncode == 0, r.stderr
    lines = [ln for ln in (r.stdout + r.stderr).splitlines() if "LargeDeflectionWarning" in ln]
    assert len(lines) == 1
    assert re.fullmatch(
        r"warning \(LargeDeflectionWarning\): beam 'beam' deflected by 18\.\d % of its "
        r"length, .*FlexibleBody\(\.\.\., frames=2\) \(--set frames=2, .*under 1 %",
        lines[0],
    ), lines[0]
    assert ".py:" not in r.stderr  # no source location
