"""Nastran FE data for a reduced body: matrices from OP4 files, grid points from a BDF.

The usual export of a Nastran model for a flexible body is its g-set mass and stiffness,
``MGG`` and ``KGG``, written by DMAP ``OUTPUT4`` (text or binary), and the grid points of
the bulk data. :func:`read_op4` reads every matrix of an OP4 file (text or binary; dense,
sparse or BIGMAT sparse; real or complex, single or double precision), following the
record layout of MSC's OUTPUT4 description; :func:`read_bdf_grids` reads the ``GRID``
cards (small, large and free field, ``INCLUDE`` files followed); :func:`read_nastran`
puts them into an :class:`~jflex.fem.FEModel`.

The g-set has six coordinates a grid point (T1 T2 T3 R1 R2 R3), the grid points in
ascending ID. A solid model has no rotational stiffness or mass: its rotational rows and
columns are zero and are dropped; a model where they are not (shells, beams) is refused,
naming the grid point (:class:`~jflex.fem.FEModel` holds translations only). Grid points
must be given in the basic coordinate system (CP = CD = 0). Units are the model's own
(MGG includes Nastran's ``WTMASS``).

pyNastran (the usual Python route) is not used: its release at the time of writing
requires numpy < 2, which jax does not run with.
"""

from __future__ import annotations

import gzip
import re
import struct
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from .fe_model import FEModel

# ------------------------------------------------------------------------------------ OP4

_REAL_WORDS = {1: 1, 2: 2, 3: 1, 4: 2}  # 4-byte words per real number, by matrix type


def read_op4(path: str | Path) -> dict[str, np.ndarray]:
    """Every matrix of an OP4 file, by name, as dense numpy arrays (float64, complex128
    for complex types). Text or binary (detected), 32-bit records, either byte order;
    gzip-compressed files are read as they are."""
    path = Path(path)
    data = path.read_bytes()
    if data[:2] == b"\x1f\x8b":
        data = gzip.decompress(data)
    if not data:
        raise ValueError(f"{path}: empty OP4 file")
    binary = [e for e in "<>" if len(data) >= 4 and struct.unpack(e + "i", data[:4])[0] == 24]
    if len(data) >= 4 and 48 in (struct.unpack(e + "i", data[:4])[0] for e in "<>"):
        raise ValueError(f"{path}: 64-bit binary OP4 is not supported; write it as text")
    if binary:
        matrices = _read_binary(path, data, binary[0])
    else:
        matrices = _read_text(path, data.decode("ascii", errors="replace").splitlines())
    out: dict[str, np.ndarray] = {}
    for name, A in matrices:
        if name in out:
            raise ValueError(f"{path}: matrix {name!r} appears twice")
        out[name] = A
    if not out:
        raise ValueError(f"{path}: no matrices in the OP4 file")
    return out


def _matrix(path, name, ncols, nrows, ntype):
    if ntype not in _REAL_WORDS:
        raise ValueError(f"{path}: matrix {name!r} has unknown type {ntype} (1-4)")
    if ncols <= 0 or nrows == 0:
        raise ValueError(f"{path}: matrix {name!r} has shape ({nrows}, {ncols})")
    return np.zeros((abs(nrows), ncols), dtype=complex if ntype > 2 else float)


def _store(path, A, name, icol, irow, values):
    """Put the consecutive values of column icol from row irow (1-based)."""
    nrows, ncols = A.shape
    if not (1 <= icol <= ncols and 1 <= irow and irow - 1 + len(values) <= nrows):
        raise ValueError(
            f"{path}: matrix {name!r}: column {icol}, rows {irow}..{irow + len(values) - 1} "
            f"outside its shape ({nrows}, {ncols})"
        )
    A[irow - 1 : irow - 1 + len(values), icol - 1] = values


def _numbers(reals, ntype):
    reals = np.asarray(reals, dtype=float)
    return reals[0::2] + 1j * reals[1::2] if ntype > 2 else reals


# ----------------------------------------------------------------------------- text OP4

_FORMAT = re.compile(r"(\d+)\s*[EDG]\s*(\d+)\s*\.\s*(\d+)", re.IGNORECASE)


def _read_text(path, lines):
    """(name, matrix) of each matrix of a text OP4 file."""
    i = 0

    def ints(k):
        line = lines[k]
        try:
            return [int(s) for s in line.split()]
        except ValueError:
            raise ValueError(f"{path}:{k + 1}: expected integers, got {line!r}") from None

    while i < len(lines):
        head = lines[i]
        if not head.strip():
            i += 1
            continue
        try:
            ncols, nrows, _form, ntype = (int(head[k : k + 8]) for k in range(0, 32, 8))
        except ValueError:
            raise ValueError(f"{path}:{i + 1}: not an OP4 matrix header: {head!r}") from None
        name = head[32:40].strip()
        fmt = _FORMAT.search(head[40:])
        if fmt is None:
            raise ValueError(f"{path}:{i + 1}: no number format (e.g. 1P,3E23.16) in {head!r}")
        width = int(fmt.group(2))
        A = _matrix(path, name, ncols, nrows, ntype)
        big = nrows < 0 or abs(nrows) > 65535
        i += 1

        def values(k):
            """The value lines from line k on (every line until the next integer record):
            (reals, next line)."""
            reals = []
            while k < len(lines) and _is_value_line(lines[k]):
                line = lines[k].rstrip()
                try:
                    reals += [
                        _fortran_real(line[j : j + width])
                        for j in range(0, len(line), width)
                        if line[j : j + width].strip()
                    ]
                except ValueError:
                    raise ValueError(f"{path}:{k + 1}: bad value in {line!r}") from None
                k += 1
            return reals, k

        while True:
            if i >= len(lines):
                raise ValueError(f"{path}: matrix {name!r} ends without its closing record")
            rec = ints(i)
            if len(rec) != 3:
                raise ValueError(f"{path}:{i + 1}: expected 'column, row, words', got {rec}")
            icol, irow, _nw = rec
            i += 1
            if icol > ncols:  # the closing record and its dummy value
                i += 1 if i < len(lines) and _is_value_line(lines[i]) else 0
                break
            if irow > 0:  # dense: the column's values from row irow on
                reals, i = values(i)
                _store(path, A, name, icol, irow, _numbers(reals, ntype))
                continue
            # sparse: strings, each a header (IS, or L+1 and the row with BIGMAT) and values
            while i < len(lines) and not _is_value_line(lines[i]) and len(ints(i)) in (1, 2):
                head_ints = ints(i)
                if big:
                    if len(head_ints) != 2:
                        raise ValueError(f"{path}:{i + 1}: expected a BIGMAT string header")
                    row = head_ints[1]
                else:
                    if len(head_ints) != 1:
                        raise ValueError(f"{path}:{i + 1}: expected a string header")
                    words = head_ints[0] // 65536 - 1
                    row = head_ints[0] - 65536 * (words + 1)
                reals, i = values(i + 1)
                _store(path, A, name, icol, row, _numbers(reals, ntype))
        yield name, A


_INTEGERS = re.compile(r"\s*[+-]?\d+(\s+[+-]?\d+)*\s*")
_MATRIX_HEADER = re.compile(r"(\s*[+-]?\d+){4}\s*\S")


def _is_value_line(line: str) -> bool:
    """Whether a text OP4 line holds values: not a record of integers (column, string
    headers) and not the next matrix's header."""
    return bool(line.strip()) and not (_INTEGERS.fullmatch(line) or _MATRIX_HEADER.match(line[:33]))


def _fortran_real(text: str) -> float:
    """A Fortran/Nastran real: '1.5E-3', '1.5D-3', '1.5-3', '1.0-100' (an exponent without
    its letter), 'NaN'; raises ValueError."""
    s = text.strip().upper().replace("D", "E")
    if "E" not in s and "N" not in s:
        s = _EXPONENT.sub(r"E\1", s)
    return float(s)


# --------------------------------------------------------------------------- binary OP4


def _records(path, data, endian):
    """The payloads of the file's Fortran sequential records."""
    k = 0
    while k < len(data):
        if k + 4 > len(data):
            raise ValueError(f"{path}: truncated record marker at byte {k}")
        (n,) = struct.unpack_from(endian + "i", data, k)
        end = k + 4 + n
        if n < 0 or end + 4 > len(data) or struct.unpack_from(endian + "i", data, end)[0] != n:
            raise ValueError(f"{path}: corrupt record at byte {k}")
        yield data[k + 4 : end]
        k = end + 4


def _read_binary(path, data, endian):
    """(name, matrix) of each matrix of a binary OP4 file."""
    records = _records(path, data, endian)
    for head in records:
        if len(head) != 24:
            raise ValueError(f"{path}: expected a 24-byte matrix header, got {len(head)} bytes")
        ncols, nrows, _form, ntype = struct.unpack_from(endian + "4i", head)
        name = head[16:24].decode("ascii", errors="replace").strip()
        A = _matrix(path, name, ncols, nrows, ntype)
        big = nrows < 0 or abs(nrows) > 65535
        wpr = _REAL_WORDS[ntype]
        real = endian + ("d" if wpr == 2 else "f")
        while True:
            rec = next(records, None)
            if rec is None:
                raise ValueError(f"{path}: matrix {name!r} ends without its closing record")
            icol, irow, nw = struct.unpack_from(endian + "3i", rec)
            body = rec[12:]
            if icol > ncols:
                break
            if irow > 0:  # dense: nw words of values from row irow on
                n = nw // wpr
                reals = struct.unpack_from(f"{real[0]}{n}{real[1]}", body)
                _store(path, A, name, icol, irow, _numbers(reals, ntype))
                continue
            k = 0
            while k < len(body):  # strings: a header, then L words of values
                if big:
                    l1, row = struct.unpack_from(endian + "2i", body, k)
                    words, k = l1 - 1, k + 8
                else:
                    (IS,) = struct.unpack_from(endian + "i", body, k)
                    words = IS // 65536 - 1
                    row, k = IS - 65536 * (words + 1), k + 4
                n = words // wpr
                if words < 0 or k + 4 * words > len(body):
                    raise ValueError(f"{path}: matrix {name!r}: bad string in column {icol}")
                reals = struct.unpack_from(f"{real[0]}{n}{real[1]}", body, k)
                k += 4 * words
                _store(path, A, name, icol, row, _numbers(reals, ntype))
        yield name, A


# ------------------------------------------------------------------------------------ BDF

_EXPONENT = re.compile(r"(?<=[0-9.])([+-])(?=\d+$)")
_BEGIN_BULK = re.compile(r"\s*BEGIN\s+BULK", re.IGNORECASE)


def _real(text: str, where: str) -> float:
    """A Nastran real: '1.5', '1.5E-3', '1.5D-3', '1.5-3' (exponent without E)."""
    try:
        return _fortran_real(text)
    except ValueError:
        raise ValueError(f"{where}: {text.strip()!r} is not a real number") from None


def _int(text: str, where: str, default: int = 0) -> int:
    s = text.strip()
    if not s:
        return default
    try:
        return int(s)
    except ValueError:
        raise ValueError(f"{where}: {s!r} is not an integer") from None


def _bulk_cards(path: Path, seen: set[Path] | None = None):
    """(card fields, where) of a bulk data file, comments dropped, continuations joined,
    INCLUDE files followed; the executive and case control before BEGIN BULK skipped."""
    seen = set() if seen is None else seen
    path = Path(path).resolve()
    if path in seen:
        raise ValueError(f"{path}: included twice (an INCLUDE loop)")
    seen.add(path)
    lines = [ln.expandtabs(8) for ln in path.read_text(errors="replace").splitlines()]
    begin = [k for k, ln in enumerate(lines) if _BEGIN_BULK.match(ln)]
    if begin:
        lines = [""] * (begin[0] + 1) + lines[begin[0] + 1 :]
    card: list[str] | None = None
    where = ""
    for lineno, raw in enumerate(lines, start=1):
        line = raw.split("$", 1)[0].rstrip()
        if not line.strip():
            continue
        upper = line.upper()
        if upper.startswith("ENDDATA"):
            break
        if upper.startswith("INCLUDE"):
            if card is not None:
                yield card, where
                card = None
            name = line.split(None, 1)[1].strip().strip("'\"")
            yield from _bulk_cards(path.parent / name, seen)
            continue
        if "," in line:  # free field: a line holds 8 data fields (4 for a large card)
            fields = [f.strip() for f in line.split(",")]
            cont = fields[0] == "" or fields[0][0] in "+*"
            large = (card[0] if cont and card else fields[0]).endswith("*")
            n = 4 if large else 8
            data = (fields[1 : 1 + n] + [""] * n)[:n]
            fields = data if cont else [fields[0], *data]
        elif line[0] in "+* ":
            cont = True
            fields = _fixed_fields(line, card is not None and card[0].endswith("*"))[1:]
        else:
            cont = False
            fields = _fixed_fields(line, line[:8].strip().endswith("*"))
        if cont:
            if card is None:
                raise ValueError(f"{path}:{lineno}: a continuation line without a card")
            card += fields
            continue
        if card is not None:
            yield card, where
        card, where = fields, f"{path}:{lineno}"
    if card is not None:
        yield card, where


def _fixed_fields(line: str, large: bool) -> list[str]:
    """The fields of a small (8 chars) or large (16 chars) field line, without the
    continuation field at the end."""
    line = line.ljust(80)
    width = 16 if large else 8
    fields = [line[:8].strip()]
    fields += [line[k : k + width].strip() for k in range(8, 72, width)]
    return fields


def read_bdf_grids(path: str | Path) -> dict[int, np.ndarray]:
    """The GRID points of a bulk data file: ID -> coordinates (3,) in the basic system.
    Raises for a grid point given or measured in another coordinate system (CP or CD not
    0) and for scalar points."""
    grids: dict[int, np.ndarray] = {}
    defaults = {"cp": 0, "cd": 0}
    cards = list(_bulk_cards(Path(path)))
    for fields, where in cards:
        if fields[0].upper().rstrip("*") == "GRDSET":
            f = fields + [""] * 8
            defaults = {"cp": _int(f[2], where), "cd": _int(f[6], where)}
    for fields, where in cards:
        kind = fields[0].upper().rstrip("*")
        if kind == "SPOINT":
            raise ValueError(f"{where}: scalar points (SPOINT) are not supported")
        if kind == "SEQGP":
            raise ValueError(
                f"{where}: SEQGP resequences the g-set, whose order (grid IDs ascending) "
                "the matrices are read in: remove it for the export"
            )
        if kind != "GRID":
            continue
        f = fields + [""] * 9
        gid = _int(f[1], where, default=-1)
        if gid <= 0:
            raise ValueError(f"{where}: GRID without a positive ID")
        cp, cd = _int(f[2], where, defaults["cp"]), _int(f[6], where, defaults["cd"])
        if cp != 0 or cd != 0:
            raise ValueError(
                f"{where}: grid {gid} uses coordinate system CP={cp}, CD={cd}: give grid "
                "points in the basic system (CP = CD = 0)"
            )
        xyz = np.array([_real(f[k], f"{where} (grid {gid})") if f[k] else 0.0 for k in (3, 4, 5)])
        if gid in grids:
            raise ValueError(f"{where}: grid {gid} given twice")
        grids[gid] = xyz
    if not grids:
        raise ValueError(f"{path}: no GRID cards")
    return dict(sorted(grids.items()))


# ------------------------------------------------------------------------------- FEModel


def read_nastran(
    op4: str | Path,
    bdf: str | Path,
    node_sets: Mapping[str, Sequence[int]],
    clamped: str,
    stiffness: str = "KGG",
    mass: str = "MGG",
) -> FEModel:
    """An :class:`~jflex.fem.FEModel` from Nastran's g-set matrices (OP4) and grid points
    (BDF). `node_sets`: name -> Nastran grid IDs; `clamped`: the set that holds the body
    frame; `stiffness`, `mass`: the matrices' names in the OP4 file. The rotational
    coordinates must be free of stiffness and mass (a solid model): they are dropped."""
    matrices = read_op4(op4)
    for name in (stiffness, mass):
        if name not in matrices:
            raise ValueError(f"{op4}: no matrix {name!r}; it has {sorted(matrices)}")
    K, M = matrices[stiffness], matrices[mass]
    grids = read_bdf_grids(bdf)
    ids = list(grids)
    N = 6 * len(ids)
    for name, A in ((stiffness, K), (mass, M)):
        if np.iscomplexobj(A):
            raise ValueError(f"{op4}: matrix {name!r} is complex")
        if A.shape != (N, N):
            raise ValueError(
                f"{op4}: matrix {name!r} is {A.shape}, but the g-set of the {len(ids)} grid "
                f"points of {bdf} has {N} coordinates (six a grid point): export the g-set "
                "(KGG, MGG) of the same model"
            )
    rot = (6 * np.arange(len(ids))[:, None] + np.arange(3, 6)[None, :]).reshape(-1)
    for name, A in ((stiffness, K), (mass, M)):
        scale = max(np.abs(A).max(), 1e-300)
        bad = np.abs(A[rot]).max(axis=1) > 1e-12 * scale
        if bad.any():
            gid = ids[int(rot[np.argmax(bad)]) // 6]
            raise ValueError(
                f"{op4}: matrix {name!r} has rotational terms at grid {gid}: only solid "
                "models (translations only, no shell or beam elements) can be read"
            )
    tr = np.setdiff1d(np.arange(N), rot)
    index = {g: i for i, g in enumerate(ids)}
    sets = {}
    for set_name, members in node_sets.items():
        missing = [int(g) for g in members if int(g) not in index]
        if missing:
            raise ValueError(f"node set {set_name!r}: grid {missing[0]} is not in {bdf}")
        sets[set_name] = [index[int(g)] for g in members]
    return FEModel(
        np.stack(list(grids.values())), M[np.ix_(tr, tr)], K[np.ix_(tr, tr)], sets, clamped
    )
