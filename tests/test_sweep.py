"""jflex.sweep without simulating: value specs, grid and zip, and the grouping of variants
into batches of equal model structure (stacked leaves, one compilation per group)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from jflex import sweep as S
from jflex.examples import get_example


def test_parse_values():
    assert S.parse_values("0:1:3") == [0.0, 0.5, 1.0]
    assert S.parse_values("1:3:3") == [1, 2, 3] and isinstance(S.parse_values("1:3:3")[0], int)
    assert S.parse_values("1:2:3") == [1.0, 1.5, 2.0]
    assert S.parse_values("2,pi") == [2, math.pi]
    assert S.parse_values("7e10") == [7e10] and S.parse_values("linear") == ["linear"]
    assert S.parse_values("4:4:1") == [4.0]
    for bad, msg in [
        ("1:2", "start:stop:count"),
        ("1:2:0", ">= 1"),
        ("1:2:1.5", ">= 1"),
        ("x:2:3", "numbers"),
        ("1:2:1", "start == stop"),
        ("1,,2", "empty item"),
    ]:
        with pytest.raises(ValueError, match=msg):
            S.parse_values(bad)


def test_variants_grid_and_zip():
    g = S.variants({"a": [1, 2], "b": [10, 20, 30]})
    assert g == [{"a": a, "b": b} for a in (1, 2) for b in (10, 20, 30)]
    z = S.variants({"a": [1, 2], "b": [10, 20]}, zip_=True)
    assert z == [{"a": 1, "b": 10}, {"a": 2, "b": 20}]
    assert S.variants({}) == [{}]
    with pytest.raises(ValueError, match="same number of values"):
        S.variants({"a": [1, 2], "b": [1]}, zip_=True)


def test_structure_groups_and_stacking():
    """Values share a structure (and a compilation); element counts and the spin-up's tip
    mass switch (0: no body) do not. Stacked leaves carry the values of every variant."""
    ex = get_example("spin-up")
    m1 = ex.build(n_elements=1, omega_s=5.0, length=9.0)
    m2 = ex.build(n_elements=1, omega_s=7.0, length=11.0)
    key = S._structure_key
    assert key(m1) == key(m2)
    assert key(ex.build(n_elements=2)) != key(m1)
    assert key(ex.build(n_elements=1, tip_mass=1.0)) != key(m1)
    assert key(ex.build(n_elements=1, formulation="linear")) != key(m1)
    st = S._stack([m1, m2, m1])
    np.testing.assert_array_equal(st.body("beam").beam.length, [9.0, 11.0, 9.0])
    assert st.body("beam").beam.n_elements == 1


def test_sweep_rejects_bad_requests_before_building():
    with pytest.raises(ValueError, match="did you mean 'omega_s'"):
        S.sweep("spin-up", {"omega": [1.0]}, out=None)
    with pytest.raises(ValueError, match="both swept and fixed"):
        S.sweep("spin-up", {"omega_s": [1.0]}, fixed={"omega_s": 2.0}, out=None)
    with pytest.raises(ValueError, match="no values"):
        S.sweep("spin-up", {"omega_s": []}, out=None)
    with pytest.raises(ValueError, match="has no output 'tip'"):
        S.sweep("spin-up", {"omega_s": [1.0]}, outputs=["tip"], out=None)
    with pytest.raises(ValueError, match="unknown implicit method"):
        S.sweep("spin-up", {"omega_s": [1.0]}, solver="implicit", method="rk4", out=None)


def test_a_sweep_too_large_for_the_memory_stops_before_compiling(monkeypatch):
    """The batch multiplies the run's memory: 64 members of a 20-element implicit spin-up
    (240 states: 14.4 x 480^3 bytes = 1.5 GB of Newton Jacobian each) exceed half of a
    pretend 16 GiB machine, before the batch is compiled; one member fits."""
    import importlib

    from jflex.solvers import Implicit

    sim = importlib.import_module("jflex.simulate")
    monkeypatch.setattr(sim, "_physical_memory", lambda: 16 * 2**30)
    monkeypatch.setattr(S, "_run_batch", lambda *a: pytest.fail("the batch was run"))
    with pytest.raises(ValueError) as err:
        S.sweep(
            "spin-up",
            {"omega_s": list(np.linspace(4.0, 8.0, 64))},
            fixed={"n_elements": 20},
            t1=0.1,
            out=None,
            solver="implicit",
        )
    msg = str(err.value)
    assert "64 members x (" in msg and "Newton Jacobian over 240 states" in msg, msg
    assert "64 variants' outputs" in msg
    sim.check_memory(11, 120, 0, Implicit(), 100, batch=1)
