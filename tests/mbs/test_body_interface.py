"""The body interface (:class:`jflex.mbs.AbstractBody`) is all that the monitors, the
outputs, the animation and the VTK export need: a body type defined only here (a point mass
on an axial spring, with no beam) shows up in every one of them. And every body class of
jflex is abstract or final (equinox's rule: no concrete method is overridden)."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest
from jaxtyping import Array, Float

import jflex
from jflex import geometry, mbs
from jflex._results import result_code
from jflex.fem import ffr
from jflex.mbs.monitors import deformation_ratios, stiffening_ratios

_EX = jnp.array([[1.0], [0.0], [0.0]])  # du/dq of the spring mass (3, 1)


class SpringMass(mbs.AbstractBody):
    """A point mass [kg] on an axial spring of rest length `length` [m] and stiffness
    [N/m] along the body's x axis: its one elastic coordinate is the stretch q [m], the
    mass sits at u = (length + q, 0, 0). Deformation ratio |q| / length."""

    name: str = eqx.field(static=True)
    mass: Float[Array, ""]
    stiffness: Float[Array, ""]
    length: Float[Array, ""]

    def __init__(self, name, mass, stiffness, length):
        self.name = name
        self.mass = jnp.asarray(mass, dtype=float)
        self.stiffness = jnp.asarray(stiffness, dtype=float)
        self.length = jnp.asarray(length, dtype=float)

    def _u(self, q_f):
        return jnp.stack([self.length + q_f[0], 0.0 * q_f[0], 0.0 * q_f[0]])

    @property
    def n_coords(self):
        return 1

    def inertia(self, q_f):
        return ffr.inertia_from_points(self._u(q_f)[None], _EX[None], self.mass[None])

    def applied_forces(self, A, omega, q_f, q_f_dot, gravity):
        u, w = self._u(q_f)[None], self.mass[None]
        qv = ffr.quadratic_velocity_from_points(
            A, omega, u, _EX[None], (_EX @ q_f_dot)[None], jnp.zeros((1, 3)), w
        )
        elastic = jnp.concatenate([jnp.zeros(6), -self.stiffness * q_f])
        return qv + ffr.gravity_force(A, gravity, self.inertia(q_f)) + elastic

    def terms(self, A, omega, q_f, q_f_dot, gravity):
        return self.mass_matrix(A, q_f), self.applied_forces(A, omega, q_f, q_f_dot, gravity)

    def dynamic_force(self, A, v, v_dot, q_f, gravity):
        M, Q = self.terms(A, v[3:6], q_f, v[6:], gravity)
        return M @ v_dot - Q

    def with_constants(self):
        return self

    def elastic_nodes(self):
        return np.zeros(1, dtype=int)

    def marker_nodes(self, marker):
        return (0,)

    def frame_nodes(self):
        return ()

    def one_frame_deflection(self, q_f):
        return None

    def strain_energy(self, q_f):
        return 0.5 * self.stiffness * q_f[0] ** 2

    def marker_names(self):
        return ("tip",)

    def marker_frame(self, q_f, marker):
        return (jnp.zeros(3) if marker is None else self._u(q_f)), jnp.eye(3)

    def marker_is_body_fixed(self, marker):
        return marker is None

    def marker_force(self, A, force, q_f, marker):
        u, _ = self.marker_frame(q_f, marker)
        return ffr.point_force(A, force, u, jnp.zeros((3, 1)) if marker is None else _EX)

    @property
    def is_flexible(self):
        return True

    def elastic_coordinate_names(self):
        return ("stretch",)

    def deformation_ratio(self, q_f):
        return jnp.abs(q_f[0]) / self.length

    @property
    def stiffening_needs_spin(self):
        return False

    def stiffening_advice(self):
        return ""

    def stiffening_ratio(self, q_f, omega, force):
        return jnp.zeros(())

    def deformation_advice(self):
        return " Stiffen the spring."

    def point_fraction(self, x):
        if x is not None and float(x) != float(self.length):
            raise ValueError(f"{self.name}: the only point is the mass at x = L")
        return 1.0

    def elastic_displacement(self, q_f, fraction):
        return self._u(q_f) - jnp.stack([self.length, 0.0, 0.0])

    def centre_line(self, q_f, per_element):
        return jnp.stack([jnp.zeros(3), self._u(q_f)])

    def centre_line_deflection(self, q_f, per_element):
        return jnp.stack([jnp.zeros(()), jnp.abs(q_f[0])])


L, G = 1.0, 9.81
EXPLICIT = jflex.solvers.Explicit()


def _pendulum() -> jflex.Model:
    """The spring mass swinging on a pin about global z from horizontal, gravity along -y:
    its static stretch m g / k is 0.1 L, and the swing stretches it further."""
    toy = SpringMass("toy", mass=1.0, stiffness=G / 0.1, length=L)
    pin = mbs.Revolute("pin", "ground", "toy", axis=(0.0, 0.0, 1.0))
    return jflex.Model([toy], [pin], gravity=(0.0, -G, 0.0))


@pytest.fixture(scope="module")
def swing():
    """A successful short run (no deformation limit): the toy stretches past 0.2 L."""
    model = _pendulum()
    ts = np.linspace(0.0, 1.0, 21)
    sol = jflex.simulate(model, 1.0, ts=ts, solver=EXPLICIT, deformation_limit=None)
    assert sol.ok, sol.failure_message()
    return sol


def test_the_new_body_is_in_the_model_and_the_monitors(swing):
    model = swing.model
    assert model.flexible_bodies() == ("toy",)
    assert model.coordinate_names() == ("pin[0]", "toy.stretch")
    stretch = np.asarray(swing.q[:, 1])
    assert stretch.max() > 0.2 * L
    r = np.asarray([deformation_ratios(model, q)[0] for q in swing.q])
    np.testing.assert_array_equal(r, np.abs(stretch) / L)
    assert float(stiffening_ratios(model, swing.q[-1], swing.qd[-1], swing.ts[-1])[0]) == 0.0
    # its energy is in the outputs: a conservative swing
    E = np.asarray(swing.total_energy())
    np.testing.assert_allclose(E, E[0], atol=1e-4 * G)


def test_deformation_limit_stops_at_the_new_body(swing):
    model = swing.model
    ts = swing.ts
    sol = jflex.simulate(model, 1.0, ts=ts, solver=EXPLICIT, deformation_limit=0.2, throw=False)
    assert int(sol.result) == result_code("deformation_limit")
    crossed = float(ts[np.argmax(np.abs(np.asarray(swing.q[:, 1])) > 0.2 * L)])
    assert 0.0 < float(sol.t_end) <= crossed
    msg = sol.failure_message()
    assert "'toy'" in msg and "> 0.2" in msg and "Stiffen the spring." in msg
    with pytest.raises(jflex.SimulationError, match="'toy'"):
        jflex.simulate(model, 1.0, ts=ts, solver=EXPLICIT, deformation_limit=0.2)


def test_tip_deflection_of_the_new_body(swing):
    d = np.asarray(swing.tip_deflection("toy"))
    np.testing.assert_allclose(d[:, 0], np.asarray(swing.q[:, 1]), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(d[:, 1:], 0.0)
    np.testing.assert_array_equal(swing.tip_deflection("toy", L), d)
    with pytest.raises(ValueError, match="only point"):
        swing.tip_deflection("toy", 0.5)


def _expected_line(sol):
    """Global centre line (T, 2, 3) of the toy: pin at the origin, mass at angle q."""
    q, s = np.asarray(sol.q[:, 0]), np.asarray(sol.q[:, 1])
    tip = (L + s)[:, None] * np.stack([np.cos(q), np.sin(q), 0 * q], 1)
    return np.stack([np.zeros_like(tip), tip], 1)


def test_geometry_and_animation_draw_the_new_body(swing, tmp_path, monkeypatch):
    fr = geometry.solution_frames(swing)
    assert set(fr.beams) == {"toy"} and not fr.bodies
    line = _expected_line(swing)
    np.testing.assert_allclose(fr.beams["toy"], line, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fr.deflection["toy"][:, 1], np.abs(swing.q[:, 1]), atol=1e-15)

    import matplotlib.pyplot as plt

    from jflex.animation import animate

    closed = []
    close = plt.close
    monkeypatch.setattr(plt, "close", lambda fig=None: (closed.append(fig), close(fig)))
    path = animate(tmp_path / "toy.gif", fr, max_frames=5)
    assert path.stat().st_size > 0
    (fig,) = closed
    drawn = [ln.get_xydata() for ln in fig.axes[0].lines]  # planar: drawn in x-y
    assert any(p.shape == (2, 2) and np.allclose(p, line[-1][:, :2], atol=1e-12) for p in drawn)


def test_vtk_holds_the_new_body(swing, tmp_path):
    import meshio

    from jflex.vtk import write_vtk

    fr = geometry.solution_frames(swing)
    write_vtk(tmp_path / "toy.pvd", fr)
    files = sorted((tmp_path / "toy_vtk").glob("*.vtu"))
    assert len(files) == swing.ts.shape[0]
    mesh = meshio.read(files[-1])
    np.testing.assert_allclose(mesh.points, _expected_line(swing)[-1], atol=1e-12)
    np.testing.assert_array_equal(mesh.cells_dict["line"], [[0, 1]])
    np.testing.assert_allclose(mesh.point_data["deflection"], [0.0, abs(float(swing.q[-1, 1]))])


def _body_classes():
    for m in pkgutil.walk_packages(jflex.__path__, "jflex."):
        importlib.import_module(m.name)
    seen, todo = [], [mbs.AbstractBody]
    while todo:
        c = todo.pop()
        if c.__module__.startswith("jflex") and c not in seen:
            seen.append(c)
        todo.extend(c.__subclasses__())
    return seen


def _check_abstract_or_final(cls, family):
    """`cls` is abstract (named Abstract*, with abstract methods) or final (nothing of the
    family subclasses it, nothing abstract is left, and it overrides no concrete method)."""
    if cls.__name__.startswith("Abstract"):
        assert inspect.isabstract(cls), cls
        return
    assert not inspect.isabstract(cls), (cls, cls.__abstractmethods__)
    assert not [c for c in family if c is not cls and issubclass(c, cls)], cls
    for base in cls.__mro__[1:]:
        if not issubclass(base, mbs.AbstractBody):
            continue
        for k, v in vars(base).items():
            concrete = callable(v) or isinstance(v, property)
            if concrete and not getattr(v, "__isabstractmethod__", False) and k != "__init__":
                if not k.startswith("__"):
                    assert k not in vars(cls), f"{cls.__name__} overrides {base.__name__}.{k}"


def test_every_body_class_is_abstract_or_final():
    family = _body_classes()
    names = {c.__name__ for c in family}
    assert {"AbstractBody", "RigidBody", "FlexibleBody"} <= names
    for cls in family:
        _check_abstract_or_final(cls, family)
    _check_abstract_or_final(SpringMass, [SpringMass])
    # the check sees an override
    with pytest.raises(AssertionError, match="overrides AbstractBody.mass_matrix"):

        class Bad(SpringMass):
            def mass_matrix(self, A, q_f):
                return jnp.eye(7)

        _check_abstract_or_final(Bad, [Bad])


def test_abstract_body_lists_the_interface():
    """What the monitors, outputs, animation and VTK use is abstract: a new body type must
    say it."""
    needed = {
        "is_flexible",
        "elastic_coordinate_names",
        "deformation_ratio",
        "stiffening_ratio",
        "stiffening_needs_spin",
        "stiffening_advice",
        "deformation_advice",
        "point_fraction",
        "elastic_displacement",
        "centre_line",
        "centre_line_deflection",
        "terms",
        "with_constants",
        "strain_energy",
    }
    assert needed <= mbs.AbstractBody.__abstractmethods__
