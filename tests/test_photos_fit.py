"""`wither photos` end to end, on photos nobody hand-tuned (issue 14).

The truth (`data_synthetic.board_photos.drying_experiment`): the embedded apple mesh (an independent
TetGen mesh, ~5k tets) made oval (x 1.15), withering in ``physical`` mode under a known Ks for 8
days (the ``solve`` contraction, as `wither photos`' default, whose volume does not depend on the
mesh; 6-hour steps, the fit 1-day ones); its skin on days 0, 4 and 8 rendered by pyrender
standing on the ChArUco board (hand-held cameras, a distorting lens, a lamp, light falloff,
noise, JPEG), put back on the board each day somewhere else and turned. Scale readings: the
truth's mass, rounded to whole grams.

From the files alone (PHOTOS.csv, board.json, MASS.csv), `wither photos` calibrates, segments,
carves the visual hull and refines it against every photo (fTetWild on the refined surface: a
mesh the truth never saw), and fits Ks with a pose and a free size per later day, jointly with
the readings. Measured values print with ``-s``."""

import csv
import json

import numpy as np
import pytest

import wither_cli
from data_synthetic.board_photos import EXPERIMENT_CLIMATE, EXPERIMENT_KS, drying_experiment

DAY = 86400.0
DAYS = (0, 4, 8)
PLACEMENTS = [(0.0, 0.004, -0.003), (12.0, -0.006, 0.002), (-9.0, 0.002, 0.007)]  # (turn_deg, x_m, y_m) per day
TRUE_KS = EXPERIMENT_KS
CLIMATE = ["--temperature", str(EXPERIMENT_CLIMATE["temperature"]), "--rh", str(EXPERIMENT_CLIMATE["rh"])]


@pytest.fixture(scope="module")
def experiment(tmp_path_factory):
    folder = tmp_path_factory.mktemp("experiment")
    return dict(folder=folder, **drying_experiment(folder, DAYS, views=6, seed=3, placements=PLACEMENTS))


@pytest.fixture(scope="module")
def small_experiment(tmp_path_factory):
    """The same kind of files, fewer (6 views of day 0): for the refusals, which stop before any fit."""
    folder = tmp_path_factory.mktemp("small_experiment")
    return dict(folder=folder, **drying_experiment(folder, (0,), views=6, seed=3, placements=PLACEMENTS[:1]))


@pytest.fixture(scope="module")
def photo_fit(experiment):
    """`wither photos` on the experiment's files alone: (fit.json, cameras.json, output folder, printed)."""
    folder = experiment["folder"]
    out = folder / "fit"
    status = wither_cli.main(["photos", "--photos", str(folder / "photos.csv"), "--board", str(folder / "board" / "board.json"),
                              "--mass", str(folder / "mass.csv"), "--out", str(out), "--fit", "ks", "--fruit", "apple",
                              "--dt", str(DAY), "--float64", "--edge-length", "0.025", *CLIMATE])
    assert status == 0
    return json.loads((out / "fit.json").read_text()), json.loads((out / "cameras.json").read_text()), out


@pytest.mark.slow  # make validate: the pipeline takes ~2 min on 2 cores (benchmarks/RESULTS.md, "Photos to a fit")
def test_cameras_from_the_files_alone(experiment, photo_fit):
    """Intrinsics within 2 % and every camera centre within 2 mm (measured: 0.04 %, 0.5 mm)."""
    _, cams, _ = photo_fit
    truth = experiment["truths"][0][0]
    intr = cams["intrinsics"]
    for k in ("fx", "fy", "cx", "cy"):
        print(f"{k}: {intr[k]:.2f} (truth {getattr(truth, k):.2f})")
        assert abs(intr[k] / getattr(truth, k) - 1) < 0.02
    centres = np.array([p["camera_centre_m"] for p in cams["photos"]])
    true_centres = np.array([t.centre for day in experiment["truths"] for t in day])
    err_mm = 1e3 * np.linalg.norm(centres - true_centres, axis=1)
    print(f"camera centres: max error {err_mm.max():.2f} mm")
    assert err_mm.max() < 2.0


@pytest.mark.slow
def test_outputs_and_day_translations(experiment, photo_fit):
    """Every output is written; each later day's move is found within 1 mm (measured <= 0.09 mm);
    the hull's volume is above the truth's (an upper bound; measured +6.2 % from 6 views)."""
    fit, _, out = photo_fit
    hull = fit["rest_mesh"]["hull_volume_m3"]
    print(f"rest volume: hull {hull * 1e6:.1f} ml, truth {experiment['volume_m3'] * 1e6:.1f} ml ({hull / experiment['volume_m3'] - 1:+.1%})")
    assert hull > experiment["volume_m3"]
    assert (out / "rest_mesh" / "hull.obj").is_file() and experiment["volume_m3"] < fit["rest_mesh"]["volume_m3"] < hull
    placed = experiment["placed"]
    poses = fit["stats"]["poses"]["times"]
    assert [p["time_days"] for p in poses] == list(DAYS[1:])
    for p, mesh in zip(poses, placed[1:]):
        moved_mm = 1e3 * (mesh.center_mass - placed[0].center_mass)
        print(f"day {p['time_days']:g}: moved ({p['x_mm']:+.2f}, {p['y_mm']:+.2f}, {p['z_mm']:+.2f}) mm (truth {np.round(moved_mm, 2)})")
        np.testing.assert_allclose([p["x_mm"], p["y_mm"], p["z_mm"]], moved_mm, atol=1.0)
    assert fit["stats"]["mass"]["fitted"] and fit["converged"]
    for sub in ("masks", "fit_overlays", "rest_mesh"):
        assert any((out / sub).iterdir()), sub
    assert (out / "mass_fit.png").is_file() and (out / "fitted_curve.csv").is_file()


@pytest.mark.slow
def test_rest_volume_within_3_percent(experiment, photo_fit):
    """The issue's goal: the rest mesh's volume within 3 % of the truth's. Measured (-s): the
    refined surface +2.4 % (before the segmentation's rim step +7.4 ... +9.4 %), the visual hull
    +6.2 % (+9.6 %). What is left is what no silhouette shows: the apple's concavities (its
    convex hull is +1.3 %) and what 6 views a day leave uncarved."""
    fit, _, _ = photo_fit
    truth = experiment["volume_m3"]
    refined, hull = fit["rest_mesh"]["volume_m3"], fit["rest_mesh"]["hull_volume_m3"]
    print(f"rest volume: refined {refined * 1e6:.1f} ml ({refined / truth - 1:+.2%}), hull {hull * 1e6:.1f} ml "
          f"({hull / truth - 1:+.2%}), truth {truth * 1e6:.1f} ml; below the board {fit['rest_mesh']['refinement']['below_board_m3'] * 1e6:.2f} ml")
    assert fit["rest_mesh"]["surface"] == "refined"
    assert abs(refined / truth - 1) < 0.03


@pytest.mark.slow
def test_ks_within_5_percent_and_covered(experiment, photo_fit):
    """The issue's goal: Ks within 5 % with its 95 % interval covering the truth (the refined rest
    surface, each later day's size free, the 9 readings). Measured (-s), 2026-12-25: +0.59 %, CI
    48.39 ... 51.24 (2778 tets). Before the masks' weight counted their correlated errors
    (`stats["mass"]["masks_variance_inflation"]`), six runs gave -3.9 ... -5.4 %, over 2658-2818
    tets of one refined surface (fTetWild is not reproducible): the masks alone say Ks 12, the
    readings alone +1.7 % on the truth's own mesh."""
    fit, _, _ = photo_fit
    ks = fit["params"]["ks"]["value"]
    lo, hi = fit["params"]["ks"]["ci95"]
    print(f"Ks {ks:.3f} (truth {TRUE_KS}; {ks / TRUE_KS - 1:+.2%}), 95 % CI {lo:.3f} .. {hi:.3f}, {fit['rest_mesh']['tets']} tets, "
          f"masks' variance x{fit['stats']['mass']['masks_variance_inflation']:.3g}")
    assert fit["rest_mesh"]["surface"] == "refined" and fit["stats"]["poses"]["scale"]
    assert abs(ks / TRUE_KS - 1) < 0.05 and lo < TRUE_KS < hi


@pytest.mark.slow
def test_turns_within_1_degree(experiment, photo_fit):
    """The issue's goal: each day's turn within 1 deg of the planted one. Measured (-s): 0.56 and
    0.72 deg off (0.59 and 0.70 with the refinement's structured Jacobian) on days 4 and 8 (their 95 % intervals +-0.3 deg do not cover: what is left is the
    rest shape's and the 128-px views'; with the true silhouettes in place of the masks 0.60 and
    0.29 deg). Before background colours were dropped from the masks 0.4 and 1.1 deg, GrabCut's
    masks running into black squares beside the fruit's shaded side (up to +4.6 % in area)."""
    fit, _, _ = photo_fit
    for p, (turn, _, _) in zip(fit["stats"]["poses"]["times"], PLACEMENTS[1:]):
        print(f"day {p['time_days']:g}: turn {p['yaw_deg']:+.2f} (planted {turn - PLACEMENTS[0][0]:+.2f}) deg")
    for p, (turn, _, _) in zip(fit["stats"]["poses"]["times"], PLACEMENTS[1:]):
        assert abs(p["yaw_deg"] - (turn - PLACEMENTS[0][0])) < 1.0


def test_bad_inputs_leave_the_folder_alone(small_experiment, tmp_path, capsys):
    folder = small_experiment["folder"]
    out = tmp_path / "keep"
    out.mkdir()
    (out / "precious.txt").write_text("x")
    board = str(folder / "board" / "board.json")

    def run(*extra, photos=str(folder / "photos.csv")):
        status = wither_cli.main(["photos", "--photos", photos, "--board", board, "--out", str(out), "--overwrite", *extra])
        err = capsys.readouterr().err.strip()
        assert status == 2 and err.startswith("error: ") and "\n" not in err, err
        return err

    # Photos of different sizes; an unreadable image; a photo without the board; a scale CSV in kg labelled as g.
    with open(folder / "photos.csv", newline="") as f:
        rows = list(csv.reader(f))
    first = folder / rows[1][0]
    from PIL import Image

    small = tmp_path / "small.jpg"
    with Image.open(first) as im:
        im.resize((512, 384)).save(small)
    broken = tmp_path / "broken.jpg"
    broken.write_bytes(b"not a jpeg")
    blank = tmp_path / "blank.jpg"
    Image.new("RGB", (1024, 768), (120, 130, 140)).save(blank)
    for bad, needle in ((small, "same size"), (broken, "broken.jpg"), (blank, "board not found")):
        table = tmp_path / f"photos_{bad.stem}.csv"
        with open(table, "w") as f:
            f.write("path,time_days\n")
            # Two days (one day alone, or one photo of a day, is refused before any photo is read):
            # the last stored photo and the bad one on day 1.
            for i, r in enumerate(rows[1:]):
                f.write(f"{(folder / r[0]).as_posix()},{1 if i == len(rows) - 2 else r[1]}\n")
            f.write(f"{bad.as_posix()},1\n")
        assert needle in run(photos=str(table))
    grams_as_kg = tmp_path / "mass_kg.csv"
    grams_as_kg.write_text("time_days,mass_g\n0,0.16\n1,0.15\n")
    assert "wrong units" in run("--mass", str(grams_as_kg), "--fruit", "apple", "--edge-length", "0.012")
    two_days = tmp_path / "photos_two_days.csv"  # the stored photos are one day's; the last two moved to day 1
    with open(two_days, "w") as f:
        f.write("path,time_days\n")
        for i, r in enumerate(rows[1:]):
            f.write(f"{(folder / r[0]).as_posix()},{1 if i >= len(rows) - 3 else r[1]}\n")
    assert "--day-size free needs --mass" in run("--day-size", "free", photos=str(two_days))
    assert sorted(p.name for p in out.iterdir()) == ["precious.txt"]
