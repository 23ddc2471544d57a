"""Nastran import (jflex.fem.nastran): OP4 matrices against files written by MSC Nastran in
six encodings, and a scikit-fem solid exported as a Nastran g-set with its grid points."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from jflex.fem import FEModel
from jflex.fem.nastran import read_bdf_grids, read_nastran, read_op4

DATA = Path(__file__).parent / "data" / "nastran"
ENCODINGS = [f"mat_{b}_{s}.op4" for b in "bt" for s in ("dn", "s1", "s2")]


@pytest.mark.parametrize("name", ENCODINGS)
def test_nastrans_six_encodings_give_the_same_matrices(name):
    """Binary and text, dense, sparse and BIGMAT sparse files of the same nine matrices,
    written by Nastran: each reads to the same arrays (to the bit), with the known ones
    exact."""
    A = read_op4(DATA / name)
    ref = read_op4(DATA / "mat_b_dn.op4")
    assert (
        sorted(A)
        == sorted(ref)
        == sorted(
            ["EYE10", "EYE5CD", "LOW", "NULL", "RND1CD", "RND1CS", "RND1RD", "RND1RS", "STRINGS"]
        )
    )
    for k in ref:
        assert A[k].shape == ref[k].shape and A[k].dtype == ref[k].dtype
        np.testing.assert_array_equal(A[k], ref[k], err_msg=k)
    np.testing.assert_array_equal(A["EYE10"], np.eye(10))
    np.testing.assert_array_equal(A["EYE5CD"], (-1 + 1j) * np.eye(5))  # complex double
    np.testing.assert_array_equal(A["NULL"], np.zeros((3, 3)))
    low = np.zeros((5, 7))  # column j holds j from a row on; column 5 is null
    for j, first in {1: 1, 2: 2, 3: 3, 4: 4, 6: 1, 7: 2}.items():
        low[first:, j - 1] = j
    np.testing.assert_array_equal(A["LOW"], low)
    assert A["RND1CD"].dtype == complex and np.abs(A["RND1CD"].imag).max() > 0
    for k in ("RND1RS", "RND1RD", "RND1CS", "RND1CD"):  # random: 16 distinct entries
        assert np.unique(A[k]).size == 16 and np.all(A[k] != 0)
    for k in ("RND1RS", "RND1CS"):  # single precision: float32 values, read exactly
        assert np.all(A[k].astype(np.complex64 if "C" in k[4:] else np.float32) == A[k])
    # STRINGS: column j holds j in strings of three rows (3-5, 9-11, ..., 27-29; the even
    # columns from row 15 on): five strings a column, single precision
    strings = np.zeros((30, 20))
    for j in range(1, 21):
        for r in range(3 if j % 2 else 15, 30, 6):
            strings[r - 1 : r + 2, j - 1] = j
    np.testing.assert_array_equal(A["STRINGS"], strings)


def test_a_free_plates_stiffness_from_nastran():
    """KGG of a free shell plate, binary and text (gzip-compressed): the two agree to the
    text's 10 digits, the matrix is symmetric, and it has exactly the six rigid-body modes
    of a free body (a misread entry breaks both)."""
    Kb = read_op4(DATA / "testplate_kgg.op4.gz")["KGG"]
    Kt = read_op4(DATA / "testplate_kgg_ascii.op4.gz")["KGG"]
    assert Kb.shape == Kt.shape == (726, 726)
    scale = np.abs(Kb).max()
    assert np.abs(Kb - Kt).max() <= 1e-9 * scale
    np.testing.assert_array_equal(Kb, Kb.T)
    w = np.linalg.eigvalsh(Kb) / np.linalg.eigvalsh(Kb)[-1]
    assert np.all(np.abs(w[:6]) < 1e-14) and w[6] > 1e-9


# --------------------------------------------------------------- a solid as a Nastran export


def _write_op4_text(path, matrices, bigmat=False):
    """OP4 text in OUTPUT4's sparse layout (as the files above): per column, strings of
    consecutive non-zero rows, each a header (IS = row + 65536 (L + 1), or L + 1 and the
    row with BIGMAT; L the string's words, 2 a double) and its values, 3 a line."""
    lines = []
    for name, A in matrices.items():
        nrows, ncols = A.shape
        lines.append(f"{ncols:8d}{-nrows if bigmat else nrows:8d}{6:8d}{2:8d}{name:<8s}1P,3E23.16")
        for j in range(ncols):
            rows = np.flatnonzero(A[:, j])
            if rows.size == 0:
                continue
            runs = np.split(rows, np.flatnonzero(np.diff(rows) > 1) + 1)
            words = sum((2 if bigmat else 1) + 2 * len(r) for r in runs)
            lines.append(f"{j + 1:8d}{0:8d}{words:8d}")
            for r in runs:
                L = 2 * len(r)
                lines.append(
                    f"{L + 1:8d}{r[0] + 1:8d}" if bigmat else f"{r[0] + 1 + 65536 * (L + 1):8d}"
                )
                vals = [f"{v:23.16E}" for v in A[r, j]]
                lines += ["".join(vals[k : k + 3]) for k in range(0, len(vals), 3)]
        lines += [f"{ncols + 1:8d}{1:8d}{1:8d}", " 1.0000000000000000E+00"]
    Path(path).write_text("\n".join(lines) + "\n")


def _gset(A):
    """A (3n, 3n) translational matrix placed in the g-set (6n, 6n), rotations zero."""
    n = A.shape[0] // 3
    tr = (6 * np.arange(n)[:, None] + np.arange(3)[None, :]).reshape(-1)
    G = np.zeros((6 * n, 6 * n))
    G[np.ix_(tr, tr)] = A
    return G


def _write_bdf(folder, ids, nodes):
    """Grid points in all three card formats (free field at full precision, large field,
    small field with Nastran's exponent-without-E reals), shuffled, half of them in an
    INCLUDE file after executive and case control and a GRDSET."""
    rng = np.random.default_rng(1)
    cards = []
    for k in rng.permutation(len(ids)):
        g, (x, y, z) = ids[k], nodes[k]
        if k % 3 == 0:
            cards.append(f"GRID,{g},,{float(x)!r},{float(y)!r},{float(z)!r}")
        elif k % 3 == 1:
            f = [f"{v:16.9E}" for v in (x, y, z)]
            cards += [f"GRID*   {g:<16d}{'':16s}{f[0]}{f[1]}*G{g}", f"{'*G' + str(g):<8s}{f[2]}"]
        else:  # small field: 8 characters a real, '1.25-1' for 1.25E-1
            f = [
                f"{v:.3E}".replace("E", "").replace("+0", "+").replace("-0", "-") for v in (x, y, z)
            ]
            cards.append(f"GRID    {g:<8d}        {f[0]:<8s}{f[1]:<8s}{f[2]:<8s}")
    half = len(cards) // 2
    (folder / "grids.bdf").write_text("$ the other grid points\n" + "\n".join(cards[half:]) + "\n")
    (folder / "model.bdf").write_text(
        "SOL 103\nCEND\nTITLE = solid bar\nBEGIN BULK\nGRDSET                                          \n"
        + "\n".join(cards[:half])
        + "\nINCLUDE 'grids.bdf'\nENDDATA\nGRID,999999,,1.,2.,3.\n"
    )


@pytest.fixture(scope="module")
def solid(tmp_path_factory):
    """A bar of 6 x 2 x 1 trilinear hexahedra (42 nodes) assembled by scikit-fem, written
    as a Nastran export: KGG, MGG (252 coordinates, rotations zero) in text OP4 and the
    grid points (IDs 101, 111, ..., coordinates rounded to 4 digits so that the small
    field holds them) in a BDF."""
    skfem = pytest.importorskip("skfem")
    from skfem.models.elasticity import lame_parameters, linear_elasticity

    mesh = skfem.MeshHex.init_tensor(
        np.linspace(0.0, 0.6, 7), np.linspace(-0.05, 0.05, 3), np.linspace(-0.025, 0.025, 2)
    )
    basis = skfem.Basis(mesh, skfem.ElementVector(skfem.ElementHex1()))
    K = skfem.asm(linear_elasticity(*lame_parameters(7e10, 0.3)), basis).toarray()

    @skfem.BilinearForm
    def mass(u, v, w):
        return 2700.0 * (u[0] * v[0] + u[1] * v[1] + u[2] * v[2])

    M = skfem.asm(mass, basis).toarray()
    nodes = np.round(basis.doflocs[:, 0::3].T, 4)
    folder = tmp_path_factory.mktemp("nastran")
    ids = [101 + 10 * i for i in range(len(nodes))]
    _write_op4_text(folder / "small.op4", {"KGG": _gset(K), "MGG": _gset(M)})
    _write_op4_text(folder / "big.op4", {"KGG": _gset(K), "MGG": _gset(M)}, bigmat=True)
    _write_bdf(folder, ids, nodes)
    root = [ids[i] for i in np.flatnonzero(nodes[:, 0] == 0.0)]
    tip = [ids[i] for i in np.flatnonzero(nodes[:, 0] == 0.6)]
    return folder, ids, nodes, M, K, {"root": root, "tip": tip}


def test_the_bdfs_grid_points(solid):
    folder, ids, nodes, *_ = solid
    grids = read_bdf_grids(folder / "model.bdf")
    assert list(grids) == ids  # ascending, the INCLUDE followed, nothing after ENDDATA
    np.testing.assert_allclose(np.stack(list(grids.values())), nodes, rtol=0, atol=1e-10)


def test_bdf_card_formats(tmp_path):
    """Tabs (expanded to 8 columns), free-field large cards with continuation markers, a
    free-field line's fields ending at its eighth (a continuation starts the card's next
    line), Nastran reals without E or with D, and case control before an indented BEGIN
    BULK."""
    (tmp_path / "m.bdf").write_text(
        "SOL 103\nCEND\n  BEGIN  BULK\n"
        "GRID\t1\t\t1.0\t2.0\t3.0\n"
        "GRID*,2,,1.5D-1,-2.+1,+G2\n+G2,4.25\n"
        "GRID,3,,7.,,,,,,+C3\n+C3,9.,9.\n"
        "grid,4,0,1.-3,,.5\n"
    )
    g = read_bdf_grids(tmp_path / "m.bdf")
    np.testing.assert_array_equal(
        np.stack(list(g.values())),
        [[1.0, 2.0, 3.0], [0.15, -20.0, 4.25], [7.0, 0.0, 0.0], [1e-3, 0.0, 0.5]],
    )
    (tmp_path / "seq.bdf").write_text("GRID,1,,0.,0.,0.\nSEQGP,1,2\n")
    with pytest.raises(ValueError, match="SEQGP resequences the g-set"):
        read_bdf_grids(tmp_path / "seq.bdf")


def test_op4_text_values_without_a_decimal_point(tmp_path):
    """Value lines are told from integer records by their form, not by a '.': NaN and
    Fortran's three-digit exponent without its letter read as they are."""
    text = (
        "       2       2       2       2A       1P,3E23.16\n"
        "       1       1       2\n"
        "                    NaN 1.0000000000000000-100\n"
        "       2       2       1\n"
        " 2.5000000000000000E+00\n"
        "       3       1       1\n"
        " 1.0000000000000000E+00\n"
    )
    (tmp_path / "a.op4").write_text(text)
    A = read_op4(tmp_path / "a.op4")["A"]
    assert np.isnan(A[0, 0]) and A[1, 0] == 1e-100 and A[1, 1] == 2.5 and A[0, 1] == 0.0


@pytest.mark.parametrize("op4", ["small.op4", "big.op4"])
def test_a_solid_read_from_nastran_is_the_fe_model(solid, op4):
    """The Nastran route gives the FE model of the matrices it was written from (the
    rotations dropped, the grid IDs mapped to nodes), and its clamped frequencies."""
    folder, ids, nodes, M, K, sets = solid
    model = read_nastran(folder / op4, folder / "model.bdf", sets, "root")
    direct = FEModel(nodes, M, K, {k: [ids.index(g) for g in v] for k, v in sets.items()}, "root")
    assert model.node_sets == direct.node_sets
    np.testing.assert_allclose(model.nodes, direct.nodes, atol=1e-10)  # the large field
    for a, b in ((model.mass, M), (model.stiffness, K)):
        np.testing.assert_allclose(np.asarray(a), b, rtol=1e-15, atol=1e-15 * np.abs(b).max())
    free = model.free_coordinates()
    f = np.sqrt(
        scipy.linalg.eigh(K[np.ix_(free, free)], M[np.ix_(free, free)], eigvals_only=True)[0]
    ) / (2 * np.pi)
    # the first bending frequency, thin direction, against Euler-Bernoulli (trilinear
    # hexahedra are stiff in bending, shear locking: within a factor of 2, not better)
    eb = 1.87510407**2 / (2 * np.pi * 0.6**2) * np.sqrt(7e10 * 0.05**2 / (12 * 2700.0))
    assert eb < f < 2 * eb


def test_nastran_input_errors_name_what_is_wrong(solid, tmp_path):
    folder, ids, nodes, M, K, sets = solid
    bdf = folder / "model.bdf"
    with pytest.raises(ValueError, match="no matrix 'KAA'"):
        read_nastran(folder / "small.op4", bdf, sets, "root", stiffness="KAA")
    with pytest.raises(ValueError, match="grid 7 is not in"):
        read_nastran(folder / "small.op4", bdf, {"root": [7]}, "root")
    (tmp_path / "cp.bdf").write_text("GRID,1,5,0.,0.,0.\nGRID,2,,1.,0.,0.\n")
    with pytest.raises(ValueError, match="grid 1 uses coordinate system CP=5"):
        read_bdf_grids(tmp_path / "cp.bdf")
    (tmp_path / "cd.bdf").write_text("GRDSET,,,,,,2\nGRID,1,,0.,0.,0.\n")
    with pytest.raises(ValueError, match="CD=2"):
        read_bdf_grids(tmp_path / "cd.bdf")
    (tmp_path / "bad.bdf").write_text("GRID,1,,0.,zero,0.\n")
    with pytest.raises(ValueError, match="'zero' is not a real number"):
        read_bdf_grids(tmp_path / "bad.bdf")
    (tmp_path / "few.bdf").write_text("GRID,1,,0.,0.,0.\nGRID,2,,1.,0.,0.\n")
    with pytest.raises(ValueError, match="g-set of the 2 grid points"):
        read_nastran(folder / "small.op4", tmp_path / "few.bdf", {"a": [1]}, "a")
    # the free plate's KGG is a shell model's: its rotations carry stiffness
    plate = "\n".join(f"GRID,{g},,{g % 11}.,{g // 11}.,0." for g in range(1, 122))
    (tmp_path / "plate.bdf").write_text(plate + "\n")
    (tmp_path / "plate.op4").write_bytes((DATA / "testplate_kgg.op4.gz").read_bytes())
    with pytest.raises(ValueError, match="no matrix 'MGG'"):
        read_nastran(tmp_path / "plate.op4", tmp_path / "plate.bdf", {"a": [1]}, "a")
    with pytest.raises(ValueError, match="rotational terms at grid 1: only solid"):
        read_nastran(tmp_path / "plate.op4", tmp_path / "plate.bdf", {"a": [1]}, "a", mass="KGG")
    lines = (folder / "small.op4").read_text().splitlines()
    (tmp_path / "trunc.op4").write_text("\n".join(lines[:40]) + "\n")
    with pytest.raises(ValueError, match="ends without its closing record"):
        read_op4(tmp_path / "trunc.op4")
