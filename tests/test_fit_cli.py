"""``wither fit``: outputs, exit codes, one-line errors."""

import json
from pathlib import Path

import numpy as np
import pytest

from wither_cli import main

ROOT = Path(__file__).resolve().parents[1]
TARGET = ROOT / "data_synthetic" / "targets" / "sphere_mass_physical_noisy.csv"
MESH = ROOT / "data_synthetic" / "meshes" / "sphere_r35mm_1k.node"
RUN = ["--mesh", str(MESH), "--temperature", "30", "--rh", "0.3", "--dt", "86400"]


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: "), err
    return err[0]


def test_fit_writes_fit_json_plots_and_curve(tmp_path, capsys):
    out = tmp_path / "fit"
    rc = main(["fit", "--target", str(TARGET), *RUN, "--fit", "ks,diffusivity", "--out", str(out), "--quiet"])
    assert rc == 0
    err = capsys.readouterr().err
    assert "warning: identifiability" in err and "diffusivity" in err  # D does not shape a mass curve here
    fit = json.loads((out / "fit.json").read_text())
    assert set(fit) >= {"params", "converged", "correlation", "stats", "versions", "warnings"}
    assert fit["converged"] is True
    ks = fit["params"]["ks"]
    assert abs(ks["value"] / 20.0 - 1) < 0.05 and ks["ci95"][0] < ks["value"] < ks["ci95"][1]
    assert fit["params"]["diffusivity"]["ci95"][1] is None  # unbounded: not identifiable
    assert fit["stats"]["identifiable"] is False and fit["stats"]["result"] == "successful"
    assert fit["correlation"]["labels"] == ["ks", "diffusivity"]
    assert "jax" in fit["versions"] and "optimistix" in fit["versions"]
    curve = np.loadtxt(out / "fitted_curve.csv", delimiter=",", skiprows=1)
    assert (out / "fitted_curve.csv").read_text().startswith("time_days,mass_g\n")
    assert curve.shape == (61, 2) and curve[-1, 0] == pytest.approx(60.0)
    # Plain numbers (repr of NumPy scalars once wrote "np.float64(0.0)" here), one row per reading.
    res = np.loadtxt(out / "residuals.csv", delimiter=",", skiprows=1)
    target = np.loadtxt(TARGET, delimiter=",", skiprows=2)
    assert res.shape == (target.shape[0], 4) and np.allclose(res[:, :2], target[:, :2])
    for name in ("fit_overlay.png", "fit_residuals.png", "residuals.csv"):
        assert (out / name).stat().st_size > 0
    assert not list(tmp_path.glob(".fit.tmp-*"))


def test_fit_hitting_max_steps_writes_what_it_reached(tmp_path, capsys):
    out = tmp_path / "fit"
    rc = main(["fit", "--target", str(TARGET), *RUN, "--fit", "ks", "--max-steps", "2", "--out", str(out), "--quiet"])
    assert rc == 3
    line = _one_line_error(capsys)
    assert "did not converge" in line and "nonlinear_max_steps_reached" in line
    fit = json.loads((out / "fit.json").read_text())
    assert fit["converged"] is False and fit["stats"]["num_steps"] == 2
    assert any(w.startswith("not converged") for w in fit["warnings"])


def test_missing_target_one_line_error(tmp_path, capsys):
    assert main(["fit", "--target", str(tmp_path / "missing.csv"), "--fit", "ks", "--out", str(tmp_path / "x")]) == 2
    assert "not found" in _one_line_error(capsys)


BAD_CURVES = {
    "nan": ("time_days,mass_g\n0,100\n1,nan\n2,98\n", "NaN"),
    "missing_value": ("time_days\n0\n1\n", "value column"),
    "missing_time": ("mass_g\n100\n99\n", "time column"),
    "unknown_column": ("time_days,mass_g,colour\n0,100,1\n1,99,1\n", "unknown column 'colour'"),
    "non_increasing": ("time_days,mass_g\n0,100\n2,99\n2,98\n", "strictly increasing"),
    "negative_time": ("time_days,mass_g\n-1,100\n2,99\n", "non-negative"),
    "single_point": ("time_days,mass_g\n0,100\n", "at least two points"),
    "non_numeric": ("time_days,mass_g\n0,100\n1,abc\n", "non-numeric"),
}


@pytest.mark.parametrize("case", sorted(BAD_CURVES))
def test_bad_curve_one_line_error(tmp_path, capsys, case):
    text, expected = BAD_CURVES[case]
    path = tmp_path / "curve.csv"
    path.write_text(text)
    rc = main(["fit", "--target", str(path), "--fit", "ks", "--out", str(tmp_path / "out")])
    assert rc == 2
    assert expected in _one_line_error(capsys)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "argv, expected",
    [
        (["--fit", "kz"], "unknown parameter 'kz'"),
        (["--fit", "ks,ks"], "named twice"),
        (["--fit", " , "], "--fit needs at least one parameter name"),
        (["--fit", "rate"], "no effect in physical mode"),
        (["--fit", "ks", "--max-steps", "0"], "--max-steps"),
    ],
)
def test_bad_fit_arguments(tmp_path, capsys, argv, expected):
    rc = main(["fit", "--target", str(TARGET), *argv, "--out", str(tmp_path / "out")])
    assert rc == 2
    assert expected in _one_line_error(capsys)
    assert not (tmp_path / "out").exists()


def test_silhouettes_with_a_missing_manifest(tmp_path, capsys):
    rc = main(["fit", "--silhouettes", str(tmp_path / "manifest.json"), "--fit", "ks", "--out", str(tmp_path / "out")])
    assert rc == 2
    assert "manifest" in _one_line_error(capsys)
    assert not (tmp_path / "out").exists()


def test_existing_output_refused(tmp_path, capsys):
    (tmp_path / "out").mkdir()
    rc = main(["fit", "--target", str(TARGET), "--fit", "ks", "--out", str(tmp_path / "out")])
    assert rc == 2
    assert "exists" in _one_line_error(capsys)


@pytest.mark.xla_optimise(False)  # compile-bound: its fit compiles ~30 s and runs ~10 s
def test_fit_silhouettes_from_the_command_line(tmp_path, capsys):
    """``wither fit --silhouettes`` on the stored pear masks (pyrender, 2 views x 4 days),
    the pear re-sampled coarsely (12 x 16 surface, 12 mm tets, 1.07k tets: the committed
    mesh of data_synthetic/meshes/tests/, as fTetWild is not deterministic): fit.json with
    Ks near the truth (80), the overlay plot, the fitted curve."""

    from data_synthetic import make_silhouette_targets as mst

    mesh = mst.TEST_MESHES / f"{mst.fit_mesh_name(12, 16, 0.012)}.node"
    out = tmp_path / "fit"
    rc = main(["fit", "--silhouettes", str(ROOT / "data_synthetic" / "targets" / "pear_silhouettes" / "manifest.json"),
               "--mesh", str(mesh), "--fruit", "pear", "--temperature", "25", "--rh", "0.4", "--dt", "172800", "--diffusivity", "1e-10",
               "--fit", "ks", "--out", str(out), "--quiet"])
    assert rc == 0, capsys.readouterr().err
    fit = json.loads((out / "fit.json").read_text())
    assert fit["converged"] is True
    ks = fit["params"]["ks"]
    assert abs(ks["value"] / 80.0 - 1) < 0.1 and ks["ci95"][0] < ks["value"] < ks["ci95"][1]
    assert (out / "silhouette_overlay.png").stat().st_size > 0
    assert (out / "fitted_curve.csv").read_text().startswith("time_days,")


class _Captured(Exception):
    pass


def _silhouette_fit_kwargs(tmp_path, monkeypatch, argv, function="fit_silhouettes"):
    """The keywords (option objects) `wither fit --silhouettes ... ARGV` hands `fit_silhouettes`
    (``function="fit_curve"``: `wither fit --target ... ARGV`, `fit_curve`; the fit itself is replaced)."""
    import fitting

    seen = {}

    def fake_fit(*args, **kwargs):
        seen.update(kwargs)
        raise _Captured

    monkeypatch.setattr(fitting, function, fake_fit)
    manifest = ROOT / "data_synthetic" / "targets" / "pear_silhouettes" / "manifest.json"
    given = ["--silhouettes", str(manifest)] if function == "fit_silhouettes" else ["--target", str(TARGET)]
    with pytest.raises(_Captured):
        main(["fit", *given, *RUN, *argv, "--out", str(tmp_path / "out")])
    return seen


def test_curve_fit_flags_become_its_option_objects(tmp_path, monkeypatch):
    import fitting

    seen = _silhouette_fit_kwargs(tmp_path, monkeypatch, ["--fit", "ks"], function="fit_curve")
    assert seen["curve"] == fitting.curves.CurveOptions() and seen["solver"] == fitting.SolverOptions(max_steps=100)
    flags = ["--fit", "ks", "--absolute", "--save-every", "2", "--smoothness", "0.5", "--solver", "lm", "--max-steps", "7",
             "--multistart", "1", "--multistart-seed", "3"]
    seen = _silhouette_fit_kwargs(tmp_path, monkeypatch, flags, function="fit_curve")
    assert seen["curve"] == fitting.curves.CurveOptions(save_every=2, fit_scale=False, smoothness=0.5)
    assert seen["solver"] == fitting.SolverOptions(method="lm", max_steps=7, multistart=1, seed=3)


@pytest.mark.parametrize("argv, expected", [([], "default"), (["--smoothness", "0.5"], 0.5)])
def test_silhouette_fits_default_to_the_silhouette_prior_weight(tmp_path, monkeypatch, argv, expected):
    """Without --smoothness a silhouette fit gets fit_silhouettes's own default (None: the
    mask-size-scaled `fitting.silhouette_smoothness`, on the scale of its 1/area-normalised
    misfit), not the curve fits' 1; the flag still wins."""
    import fitting

    seen = _silhouette_fit_kwargs(tmp_path, monkeypatch, ["--fit", "loss_multiplier", *argv])
    assert seen["loss"].smoothness == (None if expected == "default" else expected)
    assert fitting.LossOptions().smoothness is None and fitting.silhouettes.SILHOUETTE_SMOOTHNESS < 1e-3
    assert seen["intervals"].kind == "cluster" and seen["loss"].target == "soft"


def test_silhouette_fit_intervals_flag(tmp_path, monkeypatch):
    seen = _silhouette_fit_kwargs(tmp_path, monkeypatch, ["--fit", "ks", "--intervals", "gauss-newton", "--mask-target", "binary"])
    assert seen["intervals"].kind == "gauss-newton" and seen["loss"].target == "binary"
