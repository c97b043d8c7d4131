"""Batched runs equal individual rollouts; NaN runs are flagged alone; a crashed sweep resumes."""

import subprocess
import sys

import equinox as eqx
import jax
import numpy as np
import pytest

import wither_jax as wj
from wither_jax import WitherInputError
from wither_jax.batch import batch_params, load_curves, parse_sweep, read_table, run_batch, run_sweep

STEPS, EVERY = 6, 3
SPEC = {
    "method": "lhs", "samples": 5, "seed": 2, "steps": STEPS, "save_every": EVERY, "dtype": "float64",
    "fruit": ["apple", "plum"],
    "parameters": {"ks": {"min": 10.0, "max": 40.0}, "temperature": {"min": 5.0, "max": 30.0}, "rh": [0.5, 0.8],
                   "diffusivity": {"min": 1e-10, "max": 1e-9, "log": True}, "loss_multiplier": {"min": 0.5, "max": 2.0}},
}


@pytest.fixture(scope="module")
def sweep():
    return parse_sweep(SPEC)


@pytest.fixture(scope="module")
def finished(sweep, tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "out"
    report = run_sweep(sweep, out, chunk=2, progress=False)
    return out, report


def _single(model, fruit, sweep, i):
    v = {k: float(sweep.values[k][i]) for k in sweep.values}
    p = wj.make_params(model, fruit, ks=v["ks"], diffusivity=v["diffusivity"], temperature=v["temperature"], rh=v["rh"],
                       shrinkage=v["shrinkage"], loss_multiplier=np.full(model.n_faces, v["loss_multiplier"]), dtype="float64")
    _, curve = eqx.filter_jit(wj.rollout)(model, p, wj.init_state(model, p, seed=int(sweep.run_seed(i))), STEPS, EVERY)
    return curve


def test_a_small_sweep_equals_individual_rollouts(sweep, finished):
    from wither_jax.batch._run_sweep import _models

    out, report = finished
    assert report.n_runs == 10 and report.n_chunks == 6 and report.computed == list(range(6)) and not report.flagged
    table, curves = read_table(out), load_curves(out)
    np.testing.assert_array_equal(table["run_id"], np.arange(10))
    np.testing.assert_array_equal(curves["step"], [0, 3, 6])
    models = _models(sweep)
    for i in (0, 4, 5, 9):  # both fruits (two meshes), first and last runs
        fruit = str(sweep.fruit[i])
        curve = _single(models[fruit], sweep.fruits[fruit], sweep, i)
        o = curve.observables
        np.testing.assert_allclose(curves["volume_m3"][i], o.volume_m3, rtol=1e-10)
        np.testing.assert_allclose(curves["mass_kg"][i], o.mass_kg, rtol=1e-10)
        np.testing.assert_allclose(curves["water_fraction"][i], o.water_fraction, rtol=1e-10)
        assert table["fruit"][i] == fruit and table["flag"][i] == "ok"
        assert table["volume_m3"][i] == pytest.approx(float(o.volume_m3[-1]), rel=1e-10)
        assert table["mass_loss_percent"][i] == pytest.approx(100 * (1 - float(o.mass_kg[-1] / o.mass_kg[0])), rel=1e-8)
        assert table["ks"][i] == pytest.approx(sweep.values["ks"][i])


def test_a_nan_run_is_flagged_and_the_others_are_untouched(sweep):
    model, fruit = wj.load_default_apple()
    ids = np.arange(4)
    params = batch_params(model, sweep, ids)
    clean = run_batch(model, params, sweep.run_seed(ids), STEPS, EVERY)
    bad = eqx.tree_at(lambda p: p.shrinkage, params, params.shrinkage.at[1].set(np.nan))  # past validation
    res = run_batch(model, bad, sweep.run_seed(ids), STEPS, EVERY)
    np.testing.assert_array_equal(res["nonfinite"], [False, True, False, False])
    for k in ("volume_m3", "mass_kg", "water_fraction"):
        np.testing.assert_array_equal(res[k][[0, 2, 3]], clean[k][[0, 2, 3]])
    assert not clean["nonfinite"].any()


def test_inverted_and_nonfinite_runs_are_flagged_in_the_table(sweep, tmp_path):
    from wither_jax.batch import _results

    ids = np.arange(3)
    result = {k: np.ones((3, 2)) for k in _results.OBSERVABLES}
    result["inverted_tets"] = np.array([[0, 0], [0, 4], [0, 0]])
    result["nonfinite"] = np.array([False, False, True])
    result["step"] = np.array([0, 1])
    (tmp_path / "chunks").mkdir()
    rows = _results.chunk_rows(_results.write_chunk(tmp_path, 7, sweep, ids, result))
    assert [r["flag"] for r in rows] == ["ok", "inverted", "nonfinite"]
    assert [r["inverted_tets_max"] for r in rows] == [0, 4, 0] and {r["chunk"] for r in rows} == {7}


class Crash(Exception):
    pass


def test_resume_after_a_crash_recomputes_nothing_and_loses_nothing(sweep, finished, tmp_path):
    out = tmp_path / "out"
    seen = []

    def crash_after_two(c):
        seen.append(c)
        if len(seen) == 2:
            raise Crash

    with pytest.raises(Crash):
        run_sweep(sweep, out, chunk=2, progress=False, on_chunk=crash_after_two)
    chunk_files = sorted((out / "chunks").glob("*.npz"))
    assert [p.name for p in chunk_files] == ["chunk-000000.npz", "chunk-000001.npz"]
    stamps = {p.name: p.stat().st_mtime_ns for p in chunk_files}
    assert len(read_table(out)["run_id"]) == 4  # streamed before the crash
    # A half-written temp file and a torn CSV line, as a kill mid-write would leave.
    (out / "chunks" / ".chunk-000002.npz.tmp-99").write_bytes(b"partial")
    with open(out / "runs.csv", "a") as f:
        f.write("4,apple,1.0,")

    with pytest.raises(WitherInputError, match="pass resume=True"):
        run_sweep(sweep, out, chunk=2, progress=False)
    with pytest.raises(WitherInputError, match="resume with chunk=2"):
        run_sweep(sweep, out, chunk=3, resume=True, progress=False)
    report = run_sweep(sweep, out, resume=True, progress=False)
    assert report.skipped == [0, 1] and report.computed == [2, 3, 4, 5] and report.chunk == 2
    for p in chunk_files:
        assert p.stat().st_mtime_ns == stamps[p.name]
    ref, got = read_table(finished[0]), read_table(out)
    for k in ("run_id", "volume_m3", "mass_kg", "water_fraction", "flag"):
        np.testing.assert_array_equal(got[k], ref[k])
    again = run_sweep(sweep, out, resume=True, progress=False)
    assert again.computed == [] and again.skipped == list(range(6))
    other = parse_sweep({**SPEC, "seed": 9})
    with pytest.raises(WitherInputError, match="different sweep"):
        run_sweep(other, out, resume=True, progress=False)


def test_cli_batch_end_to_end(tmp_path):
    (tmp_path / "s.toml").write_text('steps = 2\nsave_every = 1\n[parameters]\nrh = [0.5, 0.7, 0.9]\n')
    cmd = [sys.executable, "-m", "wither_cli", "batch", str(tmp_path / "s.toml"), "--out", str(tmp_path / "o"), "--chunk", "2"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=80)
    assert r.returncode == 0, r.stderr
    assert "computed 2 chunk(s) (3 runs)" in r.stdout and "runs/s" in r.stderr  # tqdm: rate and ETA
    t = read_table(tmp_path / "o")
    np.testing.assert_allclose(t["rh"], [0.5, 0.7, 0.9])
    assert t["mass_loss_percent"][0] > t["mass_loss_percent"][2] > 0  # drier air, more loss
    assert (tmp_path / "o" / "sweep.toml").read_text() == (tmp_path / "s.toml").read_text()
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=80)
    assert r.returncode == 2 and r.stderr.startswith("error: output folder") and r.stderr.count("\n") == 1
    assert "pass --resume" in r.stderr  # the library's resume=True, said as the flag
    stamps = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "o" / "chunks").glob("*.npz")}
    assert len(stamps) == 2
    # --quiet: nothing on stdout or stderr on success (no progress bar, no summary); finished chunks are skipped.
    r = subprocess.run(cmd + ["--resume", "--quiet"], capture_output=True, text=True, timeout=80)
    assert r.returncode == 0, r.stderr
    assert r.stdout == "" and r.stderr == "", (r.stdout, r.stderr)
    assert {p.name: p.stat().st_mtime_ns for p in (tmp_path / "o" / "chunks").glob("*.npz")} == stamps


def test_cli_batch_quiet_prints_nothing(tmp_path, capsys):
    """``wither batch --quiet`` computes and prints nothing on success (in process: the library prints nothing either)."""
    from wither_cli import main

    (tmp_path / "s.toml").write_text('steps = 2\nsave_every = 1\n[parameters]\nrh = [0.5, 0.7]\n')
    assert main(["batch", str(tmp_path / "s.toml"), "--out", str(tmp_path / "o"), "--cpu-devices", "0", "--quiet"]) == 0
    out, err = capsys.readouterr()
    assert out == "" and err == "", (out, err)
    assert len(read_table(tmp_path / "o")["run_id"]) == 2
    rc = main(["batch", str(tmp_path / "s.toml"), "--out", str(tmp_path / "o"), "--resume", "--chunk", "5", "--quiet"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and err.startswith("error: ") and err.endswith("resume with --chunk 2") and "\n" not in err, err


def test_devices_default_to_local(sweep):
    from wither_jax.batch import local_mesh

    assert local_mesh().devices.size == len(jax.local_devices())


@pytest.mark.parametrize("flag, value", [("--inner", "-1"), ("--cpu-devices", "-2"), ("--chunk", "-1"), ("--process-id", "1"),
                                         ("--num-processes", "-1"), ("--coordinator", "nohost")])
def test_cli_batch_bad_layout_flags_are_one_line_errors(tmp_path, capsys, flag, value):
    from wither_cli import main

    (tmp_path / "s.toml").write_text('steps = 2\nsave_every = 1\n[parameters]\nrh = [0.5, 0.7]\n')
    rc = main(["batch", str(tmp_path / "s.toml"), "--out", str(tmp_path / "o"), flag, value])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and flag in err[0], err
    assert not (tmp_path / "o").exists()
