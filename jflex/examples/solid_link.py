"""A solid link imported from FE data: a bar of quadratic hexahedra made by scikit-fem,
exported to Matrix Market files as an FE program would, read back into a
:class:`jflex.fem.FEModel` and reduced to a few modes (:class:`jflex.mbs.FEModalBody`) on
a hub spun up about z (issue 20).

The FE data (mass, stiffness, and the geometric stiffness of the six unit centrifugal cases
with the root face clamped) are computed once per mesh and Poisson's ratio at unit Young's
modulus and density, written under :func:`fe_data_dir`, and scaled
when the model is built: M ~ rho, K ~ E, K_G ~ rho (the centrifugal stress of a uniform
isotropic body does not depend on E), so the modulus and the density are parameters
(arrays: gradients, batches, no new export). Needs scikit-fem (``pip install scikit-fem``)
the first time a mesh is exported.
"""

from __future__ import annotations

import os
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from .. import mbs
from ..fem.fe_model import CENTRIFUGAL_CASES, FEModel, read_matrix_market
from ._registry import Example, param_docs, register

_DOCS = dict(
    youngs_modulus=("Pa", "Young's modulus E", "positive"),
    density=("kg/m^3", "density rho", "positive"),
    poisson=("", "Poisson's ratio (part of the exported FE data)", "poisson"),
    length=("m", "bar length along x (part of the FE data)", "positive"),
    width=("m", "bar width along y, in the plane of the spin (part of the FE data)", "positive"),
    height=("m", "bar height along z (part of the FE data)", "positive"),
    n_elements=("", "quadratic hexahedra along the length (2 x 1 across)", "count"),
    modes=("", "normal modes of the reduced body", "count"),
    stiffening=("", "add the FE geometric stiffness of the centrifugal load (True/False)"),
    omega_s=("rad/s", "final hub rate about z", "finite"),
    T_s=("s", "spin-up time (paper eq. 4.1)", "positive"),
    damping_stiffness=("s", "Rayleigh damping b (force -b K eta_dot)", "nonnegative"),
)


# the exporter's version: a change to export_bar changes it, so that stale data are not
# reused
EXPORT_VERSION = 1


def fe_data_dir() -> Path:
    """Where exported FE data are kept: ``$JFLEX_FE_DIR``, else
    ``$XDG_CACHE_HOME/jflex/fe`` (``~/.cache/jflex/fe``)."""
    env = os.environ.get("JFLEX_FE_DIR")
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "jflex" / "fe"


def export_bar(folder: Path, length, width, height, elements, poisson) -> dict:
    """Build the bar in scikit-fem at E = rho = 1 and write it to `folder`: nodes.csv,
    M.mtx, K.mtx, KG_<case>.mtx (Matrix Market) and sets.json; returns the node sets
    ("clamped": the face x = 0, "tip": the face x = length, "tip_centre": its centre
    node)."""
    try:
        from skfem import (
            Basis,
            BilinearForm,
            ElementHex2,
            ElementVector,
            LinearForm,
            MeshHex,
            asm,
            condense,
            solve,
        )
        from skfem.models.elasticity import lame_parameters, linear_elasticity
    except ImportError:
        raise ImportError(
            "the solid link's FE data are made by scikit-fem: pip install scikit-fem"
        ) from None
    import json

    import scipy.io
    import scipy.sparse as sp

    mesh = MeshHex.init_tensor(
        np.linspace(0.0, length, int(elements) + 1),
        np.linspace(-width / 2, width / 2, 3),
        np.linspace(-height / 2, height / 2, 2),
    )
    basis = Basis(mesh, ElementVector(ElementHex2()), intorder=4)
    lam, mu = lame_parameters(1.0, poisson)
    K = asm(linear_elasticity(lam, mu), basis)

    @BilinearForm
    def mass(u, v, w):
        return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]

    M = asm(mass, basis)
    dl = basis.doflocs  # a vector element numbers its coordinates node-major: checked
    assert np.allclose(dl[:, 0::3], dl[:, 1::3]) and np.allclose(dl[:, 0::3], dl[:, 2::3])
    nodes = dl[:, 0::3].T
    clamped = np.flatnonzero(np.isclose(nodes[:, 0], 0.0))
    tip = np.flatnonzero(np.isclose(nodes[:, 0], length))
    centre = int(tip[np.argmin(np.abs(nodes[tip, 1]) + np.abs(nodes[tip, 2]))])
    D = (3 * clamped[:, None] + np.arange(3)).ravel()
    pairs = ((0, 1), (0, 2), (1, 2))

    def unit_load(c):
        @LinearForm
        def f(v, w):
            x = w.x
            if c < 3:  # f_cc = x - x_c e_c
                fx = [x[k] * (k != c) for k in range(3)]
            else:  # f_ij = -(x_i e_j + x_j e_i)
                i, j = pairs[c - 3]
                fx = [-(x[i] * (k == j)) - x[j] * (k == i) for k in range(3)]
            return fx[0] * v[0] + fx[1] * v[1] + fx[2] * v[2]

        return asm(f, basis)

    @BilinearForm
    def geometric(u, v, w):  # int sigma_ij du_k/dx_i dv_k/dx_j
        return np.einsum("ij...,ki...,kj...->...", w["sigma"], u.grad, v.grad)

    folder.mkdir(parents=True, exist_ok=True)
    for c, name in enumerate(CENTRIFUGAL_CASES):
        u = solve(*condense(K, unit_load(c), D=D))
        g = basis.interpolate(u).grad
        eps = 0.5 * (g + np.swapaxes(g, 0, 1))
        tr = eps[0, 0] + eps[1, 1] + eps[2, 2]
        sigma = 2 * mu * eps + lam * tr * np.eye(3)[:, :, None, None]
        KG = asm(geometric, basis, sigma=sigma)
        scipy.io.mmwrite(str(folder / f"KG_{name}.mtx"), sp.coo_matrix(KG))
    scipy.io.mmwrite(str(folder / "M.mtx"), sp.coo_matrix(M), symmetry="symmetric")
    scipy.io.mmwrite(str(folder / "K.mtx"), sp.coo_matrix(K), symmetry="symmetric")
    np.savetxt(folder / "nodes.csv", nodes, delimiter=",")
    sets = {"clamped": clamped.tolist(), "tip": tip.tolist(), "tip_centre": [centre]}
    (folder / "sets.json").write_text(json.dumps(sets))
    return sets


def load_bar(length=1.0, width=0.1, height=0.05, elements=10, poisson=0.3) -> tuple:
    """The unit-scaled FE data of the bar (nodes, M, K, K_G (6, N, N), node sets), exported
    first if they are not on disk yet (:func:`fe_data_dir`)."""
    import json
    import shutil
    import uuid

    dims = "x".join(repr(float(v)) for v in (length, width, height))
    key = f"v{EXPORT_VERSION}-bar-{dims}-{int(elements)}el-nu{float(poisson)!r}"
    folder = fe_data_dir() / key
    if folder.exists() and not (folder / "sets.json").exists():  # an unfinished folder
        shutil.rmtree(folder, ignore_errors=True)
    if not (folder / "sets.json").exists():  # export to a private folder, then move it in
        tmp = folder.with_name(f"{key}.tmp-{uuid.uuid4().hex}")
        export_bar(tmp, length, width, height, elements, poisson)
        try:
            tmp.rename(folder)
        except OSError:  # another process moved its export in first: the same data
            shutil.rmtree(tmp, ignore_errors=True)
    sets = json.loads((folder / "sets.json").read_text())
    nodes = np.loadtxt(folder / "nodes.csv", delimiter=",")
    M, K = (read_matrix_market(folder / f"{k}.mtx") for k in ("M", "K"))
    KG = np.stack([read_matrix_market(folder / f"KG_{c}.mtx") for c in CENTRIFUGAL_CASES])
    return nodes, M, K, KG, sets


@param_docs(**_DOCS)
def solid_link(
    youngs_modulus=7e10,
    density=2700.0,
    poisson=0.3,
    length=1.0,
    width=0.1,
    height=0.05,
    n_elements=10,
    modes=6,
    stiffening=True,
    omega_s=60.0,
    T_s=1.0,
    damping_stiffness=1e-4,
) -> mbs.Model:
    """An aluminium bar (1 m x 0.1 m x 0.05 m by default) imported from FE data, on its
    `modes` lowest normal modes, clamped to a hub spun up to `omega_s` about global z in
    `T_s` (body "link", its markers "tip" and "tip_centre")."""
    nodes, M, K, KG, sets = load_bar(
        float(length), float(width), float(height), int(n_elements), float(poisson)
    )
    rho = jnp.asarray(density, dtype=float)
    fe = FEModel(
        nodes,
        rho * jnp.asarray(M),
        jnp.asarray(youngs_modulus, dtype=float) * jnp.asarray(K),
        sets,
        "clamped",
        geometric_stiffness=rho * jnp.asarray(KG),
    )
    link = mbs.FEModalBody(
        "link", fe, int(modes), stiffening=bool(stiffening), damping_stiffness=damping_stiffness
    )
    return mbs.Model(
        [mbs.RigidBody("hub", mass=0.0), link],
        [
            mbs.Revolute("hub", "ground", "hub", axis=(0, 0, 1), driver=mbs.SpinUp(omega_s, T_s)),
            mbs.Fixed("clamp", "hub", "link"),
        ],
    )


def solid_link_outputs(sol) -> dict:
    """The tip face's centroid in the hub frame [m]: t, tip_x, tip_y (its lag in the plane
    of the spin), tip_z."""
    p = sol.marker_position("link.tip", frame="hub")
    return {"t": sol.ts, "tip_x": p[:, 0], "tip_y": p[:, 1], "tip_z": p[:, 2]}


def _rest(model):
    return model.initial_state()


register(
    Example(
        name="solid-link",
        build=solid_link,
        outputs=solid_link_outputs,
        initial_state=_rest,
        t1=2.0,
        reference=None,
        description="Solid bar imported from FE data (scikit-fem), 6 modes, spun up about z.",
        units={"t": "s", "tip_x": "m", "tip_y": "m", "tip_z": "m"},
        solver="generalized-alpha",
        step=1e-3,
    )
)
