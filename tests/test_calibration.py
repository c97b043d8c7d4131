"""Camera calibration from a printed ChArUco board: the board files, `calibrate` on synthetic
hand-held photos (pyrender, a distorting lens, light falloff, noise, JPEG), `undistort`, refusals
and the `wither board` / `wither calibrate` commands.

Run with ``-s`` to see the measured errors.
"""

import json
import re
import zlib

import cv2
import numpy as np
import pytest
from PIL import Image

from data_synthetic.board_photos import one_line_error, render_photos
from fitting import BoardSpec, calibrate
from fitting.photos import Intrinsics, detect_board, read_board, read_cameras, read_photo, undistort, write_board, board_points
from wither_jax import WitherInputError
from wither_cli import main

SPEC = BoardSpec()  # the CLI's default: 7x5 squares of 30 mm, 22 mm markers, DICT_5X5_100


@pytest.fixture(scope="module")
def photos(tmp_path_factory):
    """Eight hand-held JPEG photos of the board and the truth behind each (seeded)."""
    return render_photos(tmp_path_factory.mktemp("photos"), SPEC, n=8, seed=0)


def _true_intrinsics(t, distorted=True):
    return Intrinsics(t.width, t.height, t.fx, t.fy, t.cx, t.cy, *((t.k1, t.k2) if distorted else (0.0, 0.0)))


def _project(spec, ids, t, intrinsics):
    rvec, _ = cv2.Rodrigues(t.rotation)
    pts, _ = cv2.projectPoints(board_points(spec, ids), rvec, t.translation, intrinsics.matrix, intrinsics.distortion)
    return pts.reshape(-1, 2)


def _angle_deg(Ra, Rb):
    return float(np.degrees(np.arccos(np.clip((np.trace(Ra.T @ Rb) - 1) / 2, -1, 1))))




def test_synthetic_photos_match_their_truth(photos):
    """The generator itself: corners detected in the photos sit where the true camera (OpenCV
    model, its pixel convention) projects them, so the truth below is the truth."""
    paths, truths = photos
    for p, t in zip(paths, truths):
        ids, corners = detect_board(read_photo(p), SPEC)
        assert len(ids) == SPEC.n_corners, p
        r = corners - _project(SPEC, ids, t, _true_intrinsics(t))
        rms = np.sqrt(np.mean(np.sum(r ** 2, axis=1)))
        print(f"{p.name}: detected vs true projection: RMS {rms:.3f} px, mean ({r[:, 0].mean():+.3f}, {r[:, 1].mean():+.3f}) px")
        assert rms < 0.2 and np.abs(r.mean(axis=0)).max() < 0.05


def test_calibrate_recovers_intrinsics_and_camera_centres(photos):
    paths, truths = photos
    cal = calibrate(paths, SPEC)
    t, i = truths[0], cal.intrinsics
    assert (i.width, i.height) == (t.width, t.height)
    rel = {k: getattr(i, k) / getattr(t, k) - 1 for k in ("fx", "fy", "cx", "cy")}
    centre_mm = [1000 * np.linalg.norm(p.camera_centre - tr.centre) for p, tr in zip(cal.photos, truths)]
    angle = [_angle_deg(p.rotation, tr.rotation) for p, tr in zip(cal.photos, truths)]
    print("intrinsics error %: " + ", ".join(f"{k} {100 * v:+.2f}" for k, v in rel.items())
          + f"; k1 {i.k1:.4f} (true {t.k1}), k2 {i.k2:.4f} (true {t.k2}); RMS {cal.rms_px:.3f} px")
    print("camera centre error mm: " + " ".join(f"{e:.2f}" for e in centre_mm) + f" (distances {[round(float(np.linalg.norm(tr.centre)), 3) for tr in truths]} m)")
    print("rotation error deg: " + " ".join(f"{a:.3f}" for a in angle))
    print("per-photo RMS px: " + " ".join(f"{p.rms_px:.3f}" for p in cal.photos))
    assert max(abs(v) for v in rel.values()) < 0.02
    assert max(centre_mm) < 2.0
    assert max(angle) < 0.5
    assert all(p.n_corners == SPEC.n_corners and 0 < p.rms_px < 0.5 for p in cal.photos)
    assert cal.intrinsics.p1 == cal.intrinsics.p2 == cal.intrinsics.k3 == 0.0  # held at 0 by default


def test_poses_with_known_intrinsics(photos):
    """A separate calibration's intrinsics: only the poses are estimated, even from one photo."""
    paths, truths = photos
    cal = calibrate(paths[:2], SPEC, intrinsics=_true_intrinsics(truths[0]))
    errors = [1000 * np.linalg.norm(p.camera_centre - t.centre) for p, t in zip(cal.photos, truths)]
    print("camera centre error with the true intrinsics, mm: " + " ".join(f"{e:.2f}" for e in errors))
    assert max(errors) < 1.0 and cal.intrinsics_std == {}
    with pytest.raises(WitherInputError) as e:
        calibrate(paths[:1], SPEC, intrinsics=Intrinsics(800, 600, 900, 900, 400, 300))
    one_line_error(e, paths[0], "960x720", "800x600")


def test_undistort_gives_the_pinhole_image(photos):
    """Undistorted with the true lens, the board's corners fall where the pinhole K alone puts them."""
    paths, truths = photos
    for p, t in list(zip(paths, truths))[:3]:
        img = undistort(read_photo(p), _true_intrinsics(t))
        assert img.shape == (t.height, t.width, 3) and img.dtype == np.uint8
        ids, corners = detect_board(img, SPEC)
        r = corners - _project(SPEC, ids, t, _true_intrinsics(t, distorted=False))
        rms = np.sqrt(np.mean(np.sum(r ** 2, axis=1)))
        # The lens moves these corners by pixels (10x the residual at least): undistorting undoes that.
        shift = np.abs(_project(SPEC, ids, t, _true_intrinsics(t)) - _project(SPEC, ids, t, _true_intrinsics(t, False))).max()
        print(f"{p.name}: undistorted corners vs pinhole truth: RMS {rms:.3f} px (the lens moved them up to {shift:.1f} px)")
        assert len(ids) == SPEC.n_corners and rms < 0.2 and shift > 10 * rms
    with pytest.raises(WitherInputError, match="calibrated at 960x720"):
        undistort(np.zeros((10, 10), np.uint8), _true_intrinsics(truths[0]))


def test_calibrate_refuses_bad_photos(photos, tmp_path):
    paths, truths = photos
    good = list(paths[:3])
    photo = read_photo(paths[0])
    table = np.median(photo[:20, :20].reshape(-1, 3), axis=0).astype(np.uint8)

    no_board = tmp_path / "no_board.jpg"
    Image.fromarray(np.broadcast_to(table, photo.shape).copy()).save(no_board, quality=90)
    with pytest.raises(WitherInputError) as e:
        calibrate(good + [no_board], SPEC)
    one_line_error(e, no_board, "board not found")

    # Only the board's two left columns of squares left visible: a few corners, too few.
    t = truths[0]
    w, h = SPEC.size_m
    region = np.array([[-w / 2 - 0.01, -h / 2 - 0.01, 0], [-w / 2 + 2 * SPEC.square_m, -h / 2 - 0.01, 0],
                       [-w / 2 + 2 * SPEC.square_m, h / 2 + 0.01, 0], [-w / 2 - 0.01, h / 2 + 0.01, 0]])
    rvec, _ = cv2.Rodrigues(t.rotation)
    quad, _ = cv2.projectPoints(region, rvec, t.translation, _true_intrinsics(t).matrix, _true_intrinsics(t).distortion)
    keep = np.zeros(photo.shape[:2], np.uint8)
    cv2.fillPoly(keep, [np.rint(quad.reshape(-1, 2)).astype(np.int32)], 1)
    few = tmp_path / "few_corners.jpg"
    Image.fromarray(np.where(keep[..., None] > 0, photo, table).astype(np.uint8)).save(few, quality=90)
    with pytest.raises(WitherInputError) as e:
        calibrate(good + [few], SPEC)
    msg = one_line_error(e, few, "need at least 8")
    n = int(re.search(r"only (\d+) board corners found", msg).group(1))
    print(f"partly covered board: {msg}")
    assert 0 < n < 8, msg

    unreadable = tmp_path / "unreadable.jpg"
    unreadable.write_bytes(b"\xff\xd8\xff\xe0 not really a JPEG")
    with pytest.raises(WitherInputError) as e:
        calibrate(good + [unreadable], SPEC)
    one_line_error(e, unreadable, "cannot read the image")

    small = tmp_path / "cropped.jpg"
    Image.fromarray(photo[:600, :800]).save(small, quality=90)
    with pytest.raises(WitherInputError) as e:
        calibrate(good + [small], SPEC)
    one_line_error(e, small, "800x600", "960x720", paths[0])

    with pytest.raises(WitherInputError) as e:
        calibrate(good + [tmp_path / "missing.jpg"], SPEC)
    one_line_error(e, "missing.jpg", "not found")
    with pytest.raises(WitherInputError, match="at least 3"):
        calibrate(good[:2], SPEC)


def test_board_files_are_true_size_and_round_trip(tmp_path):
    spec = BoardSpec("DICT_4X4_50", 6, 4, 0.025, 0.018)
    info = write_board(tmp_path / "b", spec)
    assert read_board(info["json"]) == spec
    assert json.loads(info["json"].read_text()) == {"dictionary": "DICT_4X4_50", "squares_x": 6, "squares_y": 4, "square_m": 0.025, "marker_m": 0.018}
    assert sorted(p.name for p in (tmp_path / "b").iterdir()) == ["board.json", "board.pdf", "board.png"]  # no temporary files left

    png = Image.open(info["png"])
    dpi = info["dpi"]
    assert abs(dpi - 600) < 1 and abs(png.info["dpi"][0] - dpi) < 0.01
    square_px = round(spec.square_m / 0.0254 * dpi)
    margin_px = (png.width - spec.squares_x * square_px) / 2
    assert png.height == spec.squares_y * square_px + 2 * margin_px
    ids, _ = detect_board(np.asarray(png.convert("L")), spec)
    assert len(ids) == spec.n_corners  # the printed pattern is the one the detector looks for

    # The PDF places that raster at exactly its printed size (points: 1/72 inch).
    pdf = info["pdf"].read_bytes()
    media = [float(x) for x in re.search(rb"/MediaBox \[\s*([^\]]*)\]", pdf).group(1).split()]
    assert np.allclose(media[2:], np.array([297, 210]) / 25.4 * 72, atol=0.01)  # A4 landscape
    placed = []
    for m in re.finditer(rb"stream\r?\n(.*?)\r?\nendstream", pdf, re.S):
        try:
            content = zlib.decompress(m.group(1))
        except zlib.error:
            continue
        placed += re.findall(rb"([-\d.]+)\s+0\s+0\s+([-\d.]+)\s+0\s+[-\d.]+\s+cm\s+/I\d+\s+Do", content)
    assert len(placed) == 1, placed
    width_mm, height_mm = float(placed[0][0]) / 72 * 25.4, abs(float(placed[0][1])) / 72 * 25.4
    assert abs(width_mm - png.width / dpi * 25.4) < 0.01 and abs(height_mm - png.height / dpi * 25.4) < 0.01
    assert abs(square_px / dpi * 25.4 - 25.0) < 0.01

    bad = tmp_path / "bad.json"
    for text, needle in (("{", "not valid JSON"), ('{"dictionary": "DICT_5X5_100"}', "missing squares_x"),
                         (json.dumps({**spec.to_dict(), "marker_m": 0.03}), "must be smaller"),
                         (json.dumps({**spec.to_dict(), "dictionary": "DICT_9X9"}), "unknown ArUco dictionary"),
                         (json.dumps({**spec.to_dict(), "squares_x": 30, "squares_y": 30}), "holds 50")):
        bad.write_text(text)
        with pytest.raises(WitherInputError) as e:
            read_board(bad)
        one_line_error(e, bad, needle)


def test_wither_board_and_calibrate_commands(photos, tmp_path, capsys):
    paths, truths = photos
    out = tmp_path / "board"
    assert main(["board", "--out", str(out), "--squares", "7x5", "--square-mm", "30", "--marker-mm", "22"]) == 0
    assert read_board(out / "board.json") == SPEC
    assert "board.pdf" in capsys.readouterr().out
    assert main(["board", "--out", str(out)]) == 2  # exists, no --overwrite
    assert capsys.readouterr().err.strip().count("\n") == 0
    for argv, needle in ((["--squares", "7by5"], "--squares must look like 7x5"),
                         (["--marker-mm", "40"], "must be smaller"),
                         (["--square-mm", "-3"], "--square-mm must be a positive number"),
                         (["--dictionary", "DICT_NOPE"], "unknown ArUco dictionary"),
                         (["--squares", "3x3"], "has 4 inner corners; calibration needs at least 8")):
        assert main(["board", "--out", str(tmp_path / "other"), *argv]) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and err.count("\n") == 1 and needle in err, err
    assert not (tmp_path / "other").exists()

    cams = tmp_path / "cameras.json"
    assert main(["calibrate", *map(str, paths), "--board", str(out / "board.json"), "--out", str(cams)]) == 0
    assert "reprojection RMS" in capsys.readouterr().out
    cal, direct = read_cameras(cams), calibrate(paths, SPEC)
    assert cal.intrinsics == direct.intrinsics and cal.board == SPEC
    assert [p.path for p in cal.photos] == [str(p) for p in paths]
    for a, b in zip(cal.photos, direct.photos):
        assert np.allclose(a.rotation, b.rotation) and np.allclose(a.camera_centre, b.camera_centre) and a.rms_px == b.rms_px
    saved = cams.read_bytes()

    unreadable = tmp_path / "broken.jpg"
    unreadable.write_bytes(b"nope")
    for argv, needle in (([*map(str, paths), "--out", str(cams)], "exists; pass --overwrite"),
                         ([*map(str, paths[:3]), str(unreadable), "--out", str(cams), "--overwrite"], f"{unreadable}: cannot read the image"),
                         ([*map(str, paths[:3]), "--out", str(tmp_path / "c.json"), "--board", str(tmp_path / "none.json")], "none.json: board file not found")):
        board_args = [] if "--board" in argv else ["--board", str(out / "board.json")]
        assert main(["calibrate", *argv, *board_args]) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and err.count("\n") == 1 and needle in err, err
    assert cams.read_bytes() == saved  # a refused run leaves the existing file as it was
    assert not (tmp_path / "c.json").exists()
