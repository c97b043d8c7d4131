"""Sweep files: grid / random / Latin-hypercube expansion, and every bad input as one line."""

import subprocess
import sys

import numpy as np
import pytest

from wither_jax import WitherInputError
from wither_jax.batch import SWEPT_PARAMETERS, choose_chunk, load_sweep, parse_sweep, plan_chunks


def test_grid_is_the_product_of_its_axes():
    sw = parse_sweep({"steps": 10, "parameters": {"ks": [10.0, 20.0], "temperature": {"min": 10, "max": 30, "num": 3}, "rh": 0.7}})
    assert sw.n_runs == 6
    assert sw.swept == ("ks", "temperature")
    np.testing.assert_allclose(sw.values["ks"], [10, 10, 10, 20, 20, 20])
    np.testing.assert_allclose(sw.values["temperature"], [10, 20, 30] * 2)
    np.testing.assert_allclose(sw.values["rh"], 0.7)
    assert np.all(sw.values["shrinkage"] == pytest.approx(0.84 * 840 / 1000))  # the apple's default
    assert sw.n_steps == 10 and sw.save_every == 1


def test_fruit_axis_is_outermost_and_takes_fruit_defaults():
    sw = parse_sweep({"fruit": ["apple", "plum"], "days": 2, "parameters": {"rh": [0.5, 0.8]}})
    assert list(sw.fruit) == ["apple", "apple", "plum", "plum"]
    np.testing.assert_allclose(sw.values["ks"], [16.5, 16.5, 127.0, 127.0])
    assert sw.n_steps == 48


def test_lhs_stratifies_every_axis_and_is_reproducible():
    spec = {"method": "lhs", "samples": 20, "seed": 3, "parameters": {
        "temperature": {"min": 0, "max": 20}, "diffusivity": {"min": 1e-10, "max": 1e-8, "log": True}, "rh": [0.5, 0.6]}}
    a, b = parse_sweep(spec), parse_sweep(spec)
    assert a.digest == b.digest
    np.testing.assert_array_equal(a.values["temperature"], b.values["temperature"])
    # One sample in each of the 20 equal strata of each axis.
    assert sorted(np.floor(a.values["temperature"] / 1.0).astype(int)) == list(range(20))
    logd = (np.log10(a.values["diffusivity"]) + 10) / 2 * 20
    assert sorted(np.floor(logd).astype(int)) == list(range(20))
    assert set(a.values["rh"]) == {0.5, 0.6} and np.sum(a.values["rh"] == 0.5) == 10
    assert parse_sweep({**spec, "seed": 4}).digest != a.digest


def test_random_sampling_stays_in_range():
    sw = parse_sweep({"method": "random", "samples": 50, "mode": "constant", "parameters": {"rate": {"min": 1e-7, "max": 1e-6}}})
    assert sw.n_runs == 50
    assert sw.values["rate"].min() >= 1e-7 and sw.values["rate"].max() <= 1e-6
    np.testing.assert_allclose(sw.values["shrinkage"], 1.0)  # the thesis modes' default


def test_load_sweep_reads_toml_and_resolves_paths(tmp_path):
    (tmp_path / "s.toml").write_text('method = "grid"\nsteps = 4\nmesh = "fruit.node"\n[parameters]\nks = [1.0, 2.0]\n')
    sw = load_sweep(tmp_path / "s.toml")
    assert sw.n_runs == 2 and sw.mesh == str((tmp_path / "fruit.node").resolve())


def test_chunks_never_mix_fruits():
    sw = parse_sweep({"fruit": ["apple", "grape"], "parameters": {"ks": [1.0, 2.0, 3.0, 4.0, 5.0]}})
    chunks = plan_chunks(sw, 2)
    assert [len(c) for c in chunks] == [2, 2, 1, 2, 2, 1]
    for c in chunks:
        assert len(set(sw.fruit[c])) == 1
    np.testing.assert_array_equal(np.concatenate(chunks), np.arange(10))


BAD = [
    ({"colour": "red"}, "unknown keys ['colour']"),
    ({"parameters": {"humidity": [0.5]}}, "unknown keys ['humidity']"),
    ({"parameters": {"ks": {"min": 1, "max": 2, "num": 2, "step": 1}}}, "unknown keys ['step']"),
    ({"method": "sobol"}, "method must be one of"),
    ({"mode": "fast"}, "mode must be one of"),
    ({"contraction": "squeeze"}, "contraction must be one of"),
    ({"dtype": "float16"}, "dtype must be"),
    ({"parameters": {"ks": []}}, "empty list"),
    ({"parameters": {"ks": {"min": 5, "max": 1, "num": 3}}}, "empty range"),
    ({"parameters": {"ks": {"min": 1, "max": 5, "num": 0}}}, "empty range"),
    ({"parameters": {"ks": {"min": 1, "max": 5}}}, "needs 'num'"),
    ({"parameters": {"ks": {"max": 5, "num": 2}}}, "missing 'min'"),
    ({"parameters": {"ks": [10.0, -1.0]}}, "must not be negative"),
    ({"parameters": {"diffusivity": {"min": -1e-9, "max": 1e-9, "num": 2}}}, "must not be negative"),
    ({"parameters": {"ks": [float("nan")]}}, "finite"),
    ({"parameters": {"temperature": {"min": float("nan"), "max": 3, "num": 2}}}, "finite"),
    ({"parameters": {"rh": float("inf")}}, "finite"),
    ({"parameters": {"rh": [0.5, 1.5]}}, "rh must be <= 1"),
    ({"parameters": {"temperature": [80.0]}}, "temperature must be <= 60"),
    ({"parameters": {"shrinkage": [1.2]}}, "shrinkage must be <"),
    ({"parameters": {"ks": ["high"]}}, "must be a number"),
    ({"parameters": {"ks": [True]}}, "must be a number"),
    ({"parameters": {"ks": {"min": 0, "max": 2, "log": True}}, "method": "lhs", "samples": 4}, "log range needs min > 0"),
    ({"method": "lhs"}, "needs 'samples'"),
    ({"method": "random", "samples": 0}, "samples must be at least 1"),
    ({"samples": 5}, "samples is for random/lhs"),
    ({"method": "lhs", "samples": 4, "parameters": {"ks": {"min": 1, "max": 2, "num": 3}}}, "num is for grid"),
    ({"days": 3, "steps": 5}, "either days or steps"),
    ({"steps": 0}, "steps must be positive"),
    ({"steps": 2.5}, "whole number"),
    ({"dt": -60}, "dt must be positive"),
    ({"days": float("nan")}, "days must be a finite"),
    ({"save_every": 0}, "save_every must be positive"),
    ({"fruit": "durian"}, "unknown fruit 'durian'"),
    ({"fruit": []}, "fruit must be"),
    ({"fruit": ["apple", "apple"]}, "distinct"),
    ({"mode": "constant", "parameters": {"ks": [1.0]}}, "ks only acts in physical mode"),
    ({"parameters": {"rate": [1e-6]}}, "physical mode uses ks"),
    ({"mode": "constant", "parameters": {"rate": [1e-3]}}, "must stay below 1"),
    ({"chunk": -2}, "chunk must not be negative"),
    ({"memory_gb": 0}, "memory_gb must be positive"),
    ({"parameters": "ks"}, "[parameters] must be a table"),
    ({"method": "grid", "parameters": {"ks": {"min": 1, "max": 2, "num": 3000}, "rh": {"min": 0, "max": 1, "num": 3500}}}, "split it"),
]


@pytest.mark.parametrize("spec, message", BAD, ids=[m for _, m in BAD])
def test_bad_sweeps_are_one_line_errors(spec, message):
    with pytest.raises(WitherInputError) as e:
        parse_sweep(spec)
    assert message in str(e.value)
    assert "\n" not in str(e.value)


def test_bad_files(tmp_path):
    with pytest.raises(WitherInputError, match="not found"):
        load_sweep(tmp_path / "missing.toml")
    (tmp_path / "bad.toml").write_text("method = \n")
    with pytest.raises(WitherInputError, match="cannot read sweep file"):
        load_sweep(tmp_path / "bad.toml")


def test_too_many_runs_for_memory_without_chunking():
    import wither_jax as wj

    model, _ = wj.load_default_apple()
    sw = parse_sweep({"steps": 10, "parameters": {"ks": {"min": 1, "max": 30, "num": 400}}})
    with pytest.raises(WitherInputError, match="without chunking need .* over the 0.01 GB memory budget; use chunk=4 or less"):
        choose_chunk(sw, model, 0, 1, memory_gb=0.01)
    with pytest.raises(WitherInputError, match="in chunks of 200"):
        choose_chunk(sw, model, 200, 1, memory_gb=0.01)
    assert choose_chunk(sw, model, None, 2, memory_gb=0.01) == 4  # automatic: fits, a multiple of the devices
    assert choose_chunk(sw, model, 0, 1, memory_gb=100) == 400
    assert set(SWEPT_PARAMETERS) >= set(sw.swept)


def test_cli_reports_a_bad_sweep_in_one_line_before_any_compute(tmp_path):
    (tmp_path / "s.toml").write_text('[parameters]\nks = [10.0, -3.0]\n')
    r = subprocess.run([sys.executable, "-m", "wither_cli", "batch", str(tmp_path / "s.toml"), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr.strip() == "error: parameters.ks must not be negative, got -3"
    assert not (tmp_path / "o").exists()
