"""Reading and writing TetGen ``.node`` / ``.ele`` / ``.face`` files.

The format (TetGen manual, Si 2006):

- ``.node``: header ``<#points> <dim=3> <#attributes> <#markers 0|1>``, then
  rows ``id x y z [attributes...] [marker]``.
- ``.ele``: header ``<#tets> <nodes per tet=4> <#attributes>``, then rows
  ``id n0 n1 n2 n3 [attributes...]``. The first attribute is TetGen's region
  attribute; we use it as the material id.
- ``.face``: header ``<#faces> <#markers 0|1>``, then rows
  ``id a b c [marker]``. Files written with TetGen's ``-nn`` switch carry two
  more columns (the adjacent tets); they are accepted and ignored.

``#`` starts a comment anywhere on a line; blank lines are skipped. Ids are
0- or 1-based; the base is taken from the first id of the ``.node`` file and
``.ele`` / ``.face`` rows refer to node ids in that base. Everything here is
plain NumPy and runs outside ``jit``.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np

from ._atomic import atomic_write
from ._errors import WitherInputError


_SUFFIXES = (".node", ".ele", ".face")


@dataclasses.dataclass(frozen=True)
class TetgenMesh:
    """A tetrahedral mesh as read from TetGen files; all indices 0-based.

    Attributes:
        nodes: ``(N, 3)`` float64 node coordinates, in the file's units.
        tets: ``(T, 4)`` int64 node indices of each tetrahedron.
        tet_attributes: ``(T, k)`` float64 region attributes (``k`` may be 0).
            Column 0, when present, is the material id.
        node_attributes: ``(N, m)`` float64 node attributes (``m`` may be 0).
        node_markers: ``(N,)`` int64 boundary markers, or ``None``.
        faces: ``(F, 3)`` int64 node indices of the listed faces, or ``None``
            when there is no ``.face`` file.
        face_markers: ``(F,)`` int64 face markers, or ``None``.
    """

    nodes: np.ndarray
    tets: np.ndarray
    tet_attributes: np.ndarray
    node_attributes: np.ndarray
    node_markers: np.ndarray | None = None
    faces: np.ndarray | None = None
    face_markers: np.ndarray | None = None

    @property
    def material(self) -> np.ndarray:
        """``(T,)`` int64 material id per tet (column 0 of the attributes, else 0)."""
        if self.tet_attributes.shape[1] == 0:
            return np.zeros(len(self.tets), dtype=np.int64)
        return _as_ints(np.rint(self.tet_attributes[:, 0]))


# ---------------------------------------------------------------- reading


def _base_of(path: str | os.PathLike) -> Path:
    path = Path(path)
    if path.suffix in _SUFFIXES:
        return path.with_suffix("")
    return path


def _rows(path: Path) -> tuple[list[tuple[int, list[str]]], int, list[str]]:
    """Split a file into ``(line number, tokens)`` rows, without comments.

    Returns the data rows, the header's line number and the header tokens.
    """
    if not path.is_file():
        raise WitherInputError(
            f"{path}: file not found; pass the .node/.ele file or their common base name"
        )
    try:
        text = path.read_text(encoding="utf-8", errors="strict")
    except (OSError, UnicodeDecodeError) as e:
        raise WitherInputError(f"{path}: cannot read ({e}); is it a TetGen text file?") from None
    rows = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        tokens = line.split("#", 1)[0].split()
        if tokens:
            rows.append((lineno, tokens))
    if not rows:
        raise WitherInputError(f"{path}: empty file (no header line)")
    (hline, header), body = rows[0], rows[1:]
    return body, hline, header


def _ints(path: Path, lineno: int, tokens: list[str], what: str) -> list[int]:
    out = []
    for tok in tokens:
        try:
            out.append(int(tok))
        except ValueError:
            # TetGen never writes "3.0" for an integer, but other tools do.
            try:
                val = float(tok)
            except ValueError:
                val = float("nan")
            if not np.isfinite(val) or val != int(val):
                raise WitherInputError(
                    f"{path}:{lineno}: {what} {tok!r} is not an integer"
                ) from None
            out.append(int(val))
    return out


def _table(path: Path, body, count: int, ncols: int, what: str, extra_ok: tuple[int, ...] = ()):
    """Parse ``count`` rows of ``ncols`` numbers into a float64 array."""
    if len(body) != count:
        where = f"line {body[count][0]}" if len(body) > count else "end of file"
        raise WitherInputError(
            f"{path}: {where}: header says {count} {what} but the file has {len(body)} rows"
        )
    for lineno, tokens in body:  # before the table is made: a header's column count may be absurd
        n = len(tokens)
        if n != ncols and n - ncols not in extra_ok:
            raise WitherInputError(
                f"{path}:{lineno}: expected {ncols} numbers per {what[:-1]} row "
                f"(from the header), found {n}"
            )
    table = np.empty((count, ncols), dtype=np.float64)
    for i, (lineno, tokens) in enumerate(body):
        try:
            table[i] = [float(t) for t in tokens[:ncols]]
        except ValueError:
            bad = next(t for t in tokens[:ncols] if not _is_float(t))
            raise WitherInputError(f"{path}:{lineno}: non-numeric field {bad!r}") from None
    return table


def _is_float(tok: str) -> bool:
    try:
        float(tok)
    except ValueError:
        return False
    return True


def _as_ints(values: np.ndarray) -> np.ndarray:
    """``values`` as int64 where each is a whole number int64 holds; -1 and a mismatch elsewhere
    (no cast of NaN or 1e300, which NumPy warns about and turns into garbage)."""
    whole = np.isfinite(values) & (np.abs(values) < 2.0**62)
    return np.where(whole, np.where(whole, values, 0).astype(np.int64), -1)


def _ids(path: Path, body, column: np.ndarray, what: str) -> np.ndarray:
    ids = _as_ints(column)
    bad = np.flatnonzero(ids != column)
    if bad.size:
        raise WitherInputError(f"{path}:{body[bad[0]][0]}: {what} id is not an integer")
    return ids


def _check_refs(path: Path, body, refs: np.ndarray, base: int, n_nodes: int, what: str):
    """Node references must be integers inside ``[base, base + n_nodes)``."""
    as_int = _as_ints(refs)
    bad_rows = np.flatnonzero(np.any(as_int != refs, axis=1))
    if bad_rows.size:
        raise WitherInputError(
            f"{path}:{body[bad_rows[0]][0]}: {what} node index is not an integer"
        )
    out = (as_int < base) | (as_int >= base + n_nodes)
    bad_rows = np.flatnonzero(np.any(out, axis=1))
    if bad_rows.size:
        r = bad_rows[0]
        raise WitherInputError(
            f"{path}:{body[r][0]}: node index {as_int[r][out[r]][0]} out of range "
            f"[{base}, {base + n_nodes - 1}] ({'0' if base == 0 else '1'}-based ids, "
            f"taken from the first id of the .node file)"
        )
    return as_int - base


def _check_unique(path: Path, body, ids: np.ndarray, what: str):
    order = np.argsort(ids, kind="stable")
    dup = np.flatnonzero(ids[order][1:] == ids[order][:-1])
    if dup.size:
        r = order[dup[0] + 1]
        raise WitherInputError(f"{path}:{body[r][0]}: duplicated {what} id {ids[r]}")
    return order


def _read_node(path: Path):
    body, hline, header = _rows(path)
    if len(header) < 1 or len(header) > 4:
        raise WitherInputError(
            f"{path}:{hline}: header must be '<#points> <dim 3> <#attributes> <#markers 0|1>'"
        )
    h = _ints(path, hline, header, "header field") + [3, 0, 0][len(header) - 1 :]
    n, dim, n_attr, n_mark = h[:4]
    if dim != 3:
        raise WitherInputError(f"{path}:{hline}: dimension is {dim}; only 3-D meshes are supported")
    if n <= 0 or n_attr < 0 or n_mark not in (0, 1):
        raise WitherInputError(
            f"{path}:{hline}: bad header {header}; need #points > 0, #attributes >= 0, markers 0 or 1"
        )
    table = _table(path, body, n, 4 + n_attr + n_mark, "points")
    ids = _ids(path, body, table[:, 0], "point")
    # The smallest id is the first one in any TetGen-written file; taking the
    # minimum also accepts rows listed out of order.
    first = int(np.argmin(ids))
    base = int(ids[first])
    if base not in (0, 1):
        raise WitherInputError(
            f"{path}:{body[first][0]}: smallest point id is {base}; TetGen ids start at 0 or 1"
        )
    _check_unique(path, body, ids, "point")
    out = (ids < base) | (ids >= base + n)
    if out.any():
        r = int(np.flatnonzero(out)[0])
        raise WitherInputError(
            f"{path}:{body[r][0]}: point id {ids[r]} out of range [{base}, {base + n - 1}]"
        )
    if not np.all(np.isfinite(table[:, 1:4])):
        r = int(np.flatnonzero(~np.all(np.isfinite(table[:, 1:4]), axis=1))[0])
        raise WitherInputError(f"{path}:{body[r][0]}: coordinate is NaN or infinite")
    # Ids are a permutation of base..base+n-1: put rows in id order.
    order = np.argsort(ids)
    table = table[order]
    nodes = np.ascontiguousarray(table[:, 1:4])
    attrs = np.ascontiguousarray(table[:, 4 : 4 + n_attr])
    markers = _as_ints(table[:, 4 + n_attr]) if n_mark else None
    return nodes, attrs, markers, base


def _read_ele(path: Path, base: int, n_nodes: int):
    body, hline, header = _rows(path)
    if len(header) < 2 or len(header) > 3:
        raise WitherInputError(
            f"{path}:{hline}: header must be '<#tets> <nodes per tet 4> <#attributes>'"
        )
    h = _ints(path, hline, header, "header field") + [0][len(header) - 2 :]
    n, per_tet, n_attr = h[:3]
    if per_tet != 4:
        raise WitherInputError(
            f"{path}:{hline}: {per_tet} nodes per tet; only linear 4-node tets are supported "
            "(re-run TetGen without -o2)"
        )
    if n <= 0 or n_attr < 0:
        raise WitherInputError(f"{path}:{hline}: bad header {header}; need #tets > 0")
    table = _table(path, body, n, 5 + n_attr, "tets")
    ids = _ids(path, body, table[:, 0], "tet")
    order = _check_unique(path, body, ids, "tet")
    tets = _check_refs(path, body, table[:, 1:5], base, n_nodes, "tet")
    s = np.sort(tets, axis=1)
    rep = np.flatnonzero(np.any(s[:, 1:] == s[:, :-1], axis=1))
    if rep.size:
        raise WitherInputError(f"{path}:{body[rep[0]][0]}: tet uses the same node twice")
    return tets[order], np.ascontiguousarray(table[order, 5:])


def _read_face(path: Path, base: int, n_nodes: int):
    body, hline, header = _rows(path)
    if len(header) < 1 or len(header) > 2:
        raise WitherInputError(f"{path}:{hline}: header must be '<#faces> <#markers 0|1>'")
    h = _ints(path, hline, header, "header field") + [0][len(header) - 1 :]
    n, n_mark = h[:2]
    if n < 0 or n_mark not in (0, 1):
        raise WitherInputError(f"{path}:{hline}: bad header {header}; markers must be 0 or 1")
    # TetGen's -nn adds two adjacent-tet columns per face; accept and ignore them.
    table = _table(path, body, n, 4 + n_mark, "faces", extra_ok=(2,))
    ids = _ids(path, body, table[:, 0], "face")
    order = _check_unique(path, body, ids, "face")
    faces = _check_refs(path, body, table[:, 1:4], base, n_nodes, "face")
    markers = _as_ints(table[order, 4]) if n_mark else None
    return faces[order], markers


def read_tetgen(path: str | os.PathLike) -> TetgenMesh:
    """Read a TetGen mesh (``.node`` + ``.ele``, optional ``.face``).

    Arguments:
        path: the ``.node``, ``.ele`` or ``.face`` file, or their common base
            name without extension.

    Returns:
        A `TetgenMesh` with 0-based indices. Tets are returned as written
        (orientation is not changed here).

    Raises:
        WitherInputError: a file is missing or malformed; the message names the
            file and line.
    """
    base = _base_of(path)
    node_path, ele_path, face_path = (base.with_name(base.name + s) for s in _SUFFIXES)
    nodes, node_attrs, node_markers, id_base = _read_node(node_path)
    tets, tet_attrs = _read_ele(ele_path, id_base, len(nodes))
    faces = face_markers = None
    if face_path.is_file():
        faces, face_markers = _read_face(face_path, id_base, len(nodes))
    return TetgenMesh(
        nodes=nodes,
        tets=tets,
        tet_attributes=tet_attrs,
        node_attributes=node_attrs,
        node_markers=node_markers,
        faces=faces,
        face_markers=face_markers,
    )


# ---------------------------------------------------------------- writing


def boundary_faces(tets: np.ndarray) -> np.ndarray:
    """Faces that belong to exactly one tet, wound outward for positive tets.

    Arguments:
        tets: ``(T, 4)`` int node indices, positively oriented.

    Returns:
        ``(F, 3)`` int64 node indices.
    """
    from ._topology import face_table

    return face_table(np.asarray(tets, dtype=np.int64))[0]


def _fmt_rows(ids: np.ndarray, cols: list[tuple[np.ndarray, str]]) -> str:
    parts = [ids.astype(str)]
    for arr, fmt in cols:
        for j in range(arr.shape[1]):
            parts.append(np.char.mod(fmt, arr[:, j]))
    lines = parts[0]
    for p in parts[1:]:
        lines = np.char.add(np.char.add(lines, " "), p)
    return "\n".join(lines.tolist()) + "\n"


def write_tetgen(
    base_path: str | os.PathLike,
    nodes,
    tets,
    faces=None,
    tet_attributes=None,
    *,
    face_markers=None,
    digits: int = 17,
) -> None:
    """Write ``base.node``, ``base.ele`` and (optionally) ``base.face``.

    Ids are written 0-based (TetGen and TetView read both); each file starts
    with a comment saying so. Every file is written atomically: to a temporary
    file in the same folder, then renamed over the target.

    Arguments:
        base_path: path without extension (an extension in `_SUFFIXES` is
            stripped).
        nodes: ``(N, 3)`` float coordinates.
        tets: ``(T, 4)`` int 0-based node indices.
        faces: ``None`` (write no ``.face``, and remove a stale one so that a
            later `read_tetgen` cannot pick it up), ``"boundary"`` (the
            boundary faces of `tets`, marker 1) or an ``(F, 3)`` int array.
        tet_attributes: optional ``(T,)`` or ``(T, k)`` region attributes;
            column 0 is the material id.
        face_markers: optional ``(F,)`` int markers for the faces.
        digits: significant digits for coordinates (17 round-trips float64
            exactly; 9 is plenty for shipped data in metres).

    Raises:
        WitherInputError: arrays of the wrong shape, NaN coordinates or
            indices out of range.
    """
    base = _base_of(base_path)
    nodes = np.asarray(nodes, dtype=np.float64)
    tets = np.asarray(tets)
    if nodes.ndim != 2 or nodes.shape[1] != 3 or len(nodes) == 0:
        raise WitherInputError(f"write_tetgen: nodes must have shape (N, 3), got {nodes.shape}")
    if not np.all(np.isfinite(nodes)):
        raise WitherInputError("write_tetgen: nodes contain NaN or infinite coordinates")
    if tets.ndim != 2 or tets.shape[1] != 4 or len(tets) == 0:
        raise WitherInputError(f"write_tetgen: tets must have shape (T, 4), got {tets.shape}")
    if not np.issubdtype(tets.dtype, np.integer):
        raise WitherInputError("write_tetgen: tets must be integer node indices")
    if tets.min() < 0 or tets.max() >= len(nodes):
        raise WitherInputError(
            f"write_tetgen: tet node index out of range [0, {len(nodes) - 1}] (0-based)"
        )
    if tet_attributes is None:
        tet_attributes = np.zeros((len(tets), 0))
    tet_attributes = np.asarray(tet_attributes, dtype=np.float64)
    if tet_attributes.ndim == 1:
        tet_attributes = tet_attributes[:, None]
    if tet_attributes.shape[0] != len(tets):
        raise WitherInputError(
            f"write_tetgen: tet_attributes has {tet_attributes.shape[0]} rows for {len(tets)} tets"
        )
    if isinstance(faces, str):
        if faces != "boundary":
            raise WitherInputError(f"write_tetgen: faces={faces!r}; use None, 'boundary' or an array")
        faces = boundary_faces(tets)
        if face_markers is None:
            face_markers = np.ones(len(faces), dtype=np.int64)
    if faces is not None:
        faces = np.asarray(faces)
        if faces.ndim != 2 or faces.shape[1] != 3 or not np.issubdtype(faces.dtype, np.integer):
            raise WitherInputError(f"write_tetgen: faces must be (F, 3) integers, got {faces.shape}")
        if faces.size and (faces.min() < 0 or faces.max() >= len(nodes)):
            raise WitherInputError("write_tetgen: face node index out of range (0-based)")
        if face_markers is not None:
            face_markers = np.asarray(face_markers, dtype=np.int64).reshape(-1)
            if len(face_markers) != len(faces):
                raise WitherInputError("write_tetgen: face_markers must have one entry per face")

    base.parent.mkdir(parents=True, exist_ok=True)
    note = "# written by wither-jax; ids are 0-based\n"
    n_attr = tet_attributes.shape[1]
    attr_fmt = "%d" if np.all(tet_attributes == np.rint(tet_attributes)) else "%.17g"
    atomic_write(
        base.with_name(base.name + ".node"),
        note + f"{len(nodes)} 3 0 0\n" + _fmt_rows(np.arange(len(nodes)), [(nodes, f"%.{int(digits)}g")]),
    )
    atomic_write(
        base.with_name(base.name + ".ele"),
        note
        + f"{len(tets)} 4 {n_attr}\n"
        + _fmt_rows(np.arange(len(tets)), [(tets.astype(np.int64), "%d"), (tet_attributes, attr_fmt)]),
    )
    face_path = base.with_name(base.name + ".face")
    if faces is None:
        face_path.unlink(missing_ok=True)
        return
    cols = [(faces.astype(np.int64), "%d")]
    if face_markers is not None:
        cols.append((face_markers[:, None], "%d"))
    body = _fmt_rows(np.arange(len(faces)), cols) if len(faces) else ""
    atomic_write(face_path, note + f"{len(faces)} {int(face_markers is not None)}\n" + body)
