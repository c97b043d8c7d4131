"""TetGen .node/.ele/.face reading and writing."""

import os
import re

import numpy as np
import pytest

import wither_jax as wj
from wither_jax._errors import WitherInputError
from wither_jax._tetgen import boundary_faces, read_tetgen, write_tetgen



# Two tets sharing the face (2, 3, 4), 1-based, with comments, blank lines,
# a node attribute, boundary markers, a region attribute and -nn columns.
TWO_TETS = {
    "node": """# five points, 1-based
5 3 1 1

1  0.0 0.0 0.0   0.5  1
2  1.0 0.0 0.0   0.5  1   # trailing comment
3  0.0 1.0 0.0   0.5  1
# a comment between rows
4  0.0 0.0 1.0   0.5  1
5  1.0 1.0 1.0   0.5  1
""",
    "ele": """2 4 1
1 1 2 3 4  7
2 2 3 4 5  9
""",
    "face": """6 1
1 1 3 2 1 1 -1
2 1 2 4 1 1 -1
3 1 4 3 1 1 -1
4 2 5 3 1 2 -1
5 2 4 5 1 2 -1
6 3 5 4 1 2 -1
""",
}


def _write(tmp_path, files, name="m"):
    for ext, text in files.items():
        (tmp_path / f"{name}.{ext}").write_text(text)
    return tmp_path / name


def test_hand_written_two_tets(tmp_path):
    base = _write(tmp_path, TWO_TETS)
    for path in (base, base.with_suffix(".node"), base.with_suffix(".ele")):
        m = read_tetgen(path)
        np.testing.assert_array_equal(m.tets, [[0, 1, 2, 3], [1, 2, 3, 4]])
        assert m.tets.dtype == np.int64 and m.nodes.dtype == np.float64
        np.testing.assert_array_equal(m.nodes[4], [1, 1, 1])
        np.testing.assert_array_equal(m.tet_attributes, [[7.0], [9.0]])
        np.testing.assert_array_equal(m.material, [7, 9])
        np.testing.assert_array_equal(m.node_attributes, np.full((5, 1), 0.5))
        np.testing.assert_array_equal(m.node_markers, np.ones(5))
        assert m.faces.shape == (6, 3) and m.faces.min() == 0
        np.testing.assert_array_equal(m.face_markers, np.ones(6))


def _random_mesh(rng, n=12, t=9):
    nodes = rng.normal(size=(n, 3))
    tets = np.stack([rng.choice(n, 4, replace=False) for _ in range(t)])
    return nodes, tets


def test_round_trip_written_is_0_based(tmp_path):
    rng = np.random.default_rng(0)
    nodes, tets = _random_mesh(rng)
    attrs = rng.integers(0, 2, size=len(tets))
    write_tetgen(tmp_path / "r", nodes, tets, faces="boundary", tet_attributes=attrs)
    assert "0-based" in (tmp_path / "r.node").read_text().splitlines()[0]
    m = read_tetgen(tmp_path / "r.ele")
    np.testing.assert_array_equal(m.nodes, nodes)  # 17 digits: exact
    np.testing.assert_array_equal(m.tets, tets)
    np.testing.assert_array_equal(m.material, attrs)
    np.testing.assert_array_equal(m.faces, boundary_faces(tets))
    assert m.node_markers is None and m.node_attributes.shape == (len(nodes), 0)
    # faces=None leaves no (stale) .face behind.
    write_tetgen(tmp_path / "r", nodes, tets)
    assert not (tmp_path / "r.face").exists()
    m = read_tetgen(tmp_path / "r")
    assert m.faces is None and m.tet_attributes.shape == (len(tets), 0)
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]


def test_round_trip_1_based_and_shuffled_ids(tmp_path):
    rng = np.random.default_rng(1)
    nodes, tets = _random_mesh(rng)
    perm = rng.permutation(len(nodes))  # node rows written out of id order
    rows = [f"{i + 1} {' '.join(repr(float(x)) for x in nodes[i])}" for i in perm]
    (tmp_path / "s.node").write_text(f"{len(nodes)} 3 0 0\n" + "\n".join(rows) + "\n")
    erows = [f"{k + 1} " + " ".join(str(i + 1) for i in t) for k, t in enumerate(tets)]
    (tmp_path / "s.ele").write_text(f"{len(tets)} 4 0\n" + "\n".join(erows) + "\n")
    m = read_tetgen(tmp_path / "s")
    np.testing.assert_array_equal(m.nodes, nodes)
    np.testing.assert_array_equal(m.tets, tets)


def test_boundary_faces_outward():
    nodes = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    f = boundary_faces(np.array([[0, 1, 2, 3]]))
    p = nodes[f]
    normal = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    outward = p.mean(1) - nodes.mean(0)
    assert np.all(np.einsum("ij,ij->i", normal, outward) > 0)


def _bad(files, **changes):
    out = dict(files)
    out.update(changes)
    return out


BAD = {
    "count": (_bad(TWO_TETS, ele="3 4 1\n1 1 2 3 4 7\n2 2 3 4 5 9\n"), r"m\.ele.*header says 3 tets.*2 rows"),
    "extra_row": (_bad(TWO_TETS, ele="1 4 1\n1 1 2 3 4 7\n2 2 3 4 5 9\n"), r"m\.ele: line 3"),
    "out_of_range": (_bad(TWO_TETS, ele="2 4 1\n1 1 2 3 4 7\n2 2 3 4 6 9\n"), r"m\.ele:3: node index 6 out of range \[1, 5\]"),
    "zero_in_1_based": (_bad(TWO_TETS, ele="2 4 1\n1 0 2 3 4 7\n2 2 3 4 5 9\n"), r"m\.ele:2: node index 0 out of range"),
    "dup_node_id": (
        _bad(TWO_TETS, node="3 3 0 0\n1 0 0 0\n2 1 0 0\n2 0 1 0\n", ele="1 4 0\n1 1 2 3 3\n"),
        r"m\.node:4: duplicated point id 2",
    ),
    "dup_tet_id": (_bad(TWO_TETS, ele="2 4 1\n1 1 2 3 4 7\n1 2 3 4 5 9\n"), r"m\.ele:3: duplicated tet id 1"),
    "repeated_node": (_bad(TWO_TETS, ele="2 4 1\n1 1 2 3 3 7\n2 2 3 4 5 9\n"), r"m\.ele:2: tet uses the same node twice"),
    "non_numeric": (_bad(TWO_TETS, node=TWO_TETS["node"].replace("1.0 1.0 1.0", "1.0 abc 1.0")), r"m\.node:9: non-numeric field 'abc'"),
    "nan": (_bad(TWO_TETS, node=TWO_TETS["node"].replace("1.0 1.0 1.0", "1.0 nan 1.0")), r"m\.node:9: .*NaN"),
    "per_tet": (_bad(TWO_TETS, ele="2 10 0\n"), r"m\.ele:1: 10 nodes per tet.*-o2"),
    "dim": (_bad(TWO_TETS, node="5 2 0 0\n"), r"m\.node:1: dimension is 2"),
    "columns": (_bad(TWO_TETS, ele="2 4 1\n1 1 2 3 4\n2 2 3 4 5 9\n"), r"m\.ele:2: expected 6 numbers"),
    "base": (_bad(TWO_TETS, node=TWO_TETS["node"].replace("\n1  0.0", "\n7  0.0")), r"m\.node:5: smallest point id is 2"),
    "face_range": (_bad(TWO_TETS, face="1 0\n1 1 2 9\n"), r"m\.face:2: node index 9 out of range"),
    "header_text": (_bad(TWO_TETS, ele="two 4 0\n"), r"m\.ele:1: header field 'two' is not an integer"),
    "empty": (_bad(TWO_TETS, ele="# nothing\n\n"), r"m\.ele: empty file"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_inputs(tmp_path, case):
    files, pattern = BAD[case]
    base = _write(tmp_path, files)
    with pytest.raises(WitherInputError, match=pattern) as info:
        read_tetgen(base)
    assert "\n" not in str(info.value)


def test_missing_file(tmp_path):
    with pytest.raises(WitherInputError, match=r"nothere\.node: file not found"):
        read_tetgen(tmp_path / "nothere")
    (tmp_path / "only.node").write_text(TWO_TETS["node"])
    with pytest.raises(WitherInputError, match=r"only\.ele: file not found"):
        read_tetgen(tmp_path / "only.node")


def test_write_rejects_bad_arrays(tmp_path):
    nodes = np.zeros((4, 3))
    tets = np.array([[0, 1, 2, 3]])
    with pytest.raises(WitherInputError, match="out of range"):
        write_tetgen(tmp_path / "w", nodes, tets + 1)
    with pytest.raises(WitherInputError, match="NaN"):
        write_tetgen(tmp_path / "w", np.full((4, 3), np.nan), tets)
    with pytest.raises(WitherInputError, match=re.escape("(T, 4)")):
        write_tetgen(tmp_path / "w", nodes, tets[:, :3])
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("name", sorted(wj.builtin_fruits()))
def test_embedded_meshes(name):
    """Each preset's packaged TetGen mesh (the apple's ~5k tets): positive tets, in metres, its
    ``.face`` the outward-wound boundary."""
    m = read_tetgen(wj.fruit_files(name).mesh)
    if name == "apple":
        assert 3500 <= len(m.tets) <= 6500
    p = m.nodes[m.tets]
    vol = np.einsum("ti,ti->t", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), p[:, 3] - p[:, 0])
    assert np.all(vol > 0)
    diameter = wj.builtin_fruits()[name].diameter_m
    assert 0.8 * diameter < np.ptp(m.nodes, 0).max() < 2 * diameter  # metres, the fruit's size
    np.testing.assert_array_equal(np.sort(np.sort(m.faces, 1), 0), np.sort(np.sort(boundary_faces(m.tets), 1), 0))
    # Faces wound outward: their signed-volume sum (divergence theorem) > 0.
    f = m.nodes[m.faces]
    assert np.einsum("fi,fi->f", f[:, 0], np.cross(f[:, 1], f[:, 2])).sum() > 0
