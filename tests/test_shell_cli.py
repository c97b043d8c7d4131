"""`wither simulate --skin shell`: the run folder, summary.json's "skin" object and one-line refusals."""

import json
import subprocess
import sys

import numpy as np
import pytest
import trimesh



def _wither(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "wither_cli", *args], capture_output=True, text=True, cwd=cwd)


@pytest.mark.parametrize("flags, message", [
    (["--skin-thickness", "0"], "--skin-thickness must be positive, got 0"),
    (["--skin-thickness", "1e3"], "--skin-thickness must be <= 0.01, got 1000"),  # a 1 km skin is absurd
    (["--skin-modulus", "-1e6"], "--skin-modulus must be positive"),
    (["--flesh-modulus", "0"], "--flesh-modulus must be positive"),
    (["--skin-poisson", "0.5"], "--skin-poisson must be < 0.5"),
    (["--flesh-poisson", "-1"], "--flesh-poisson must be > -1"),
    (["--skin-shrinkage", "1.5"], "--skin-shrinkage must be <= 1"),
    (["--skin-edge", "1e-6"], "--skin-edge 1e-06 m needs ~"),
    (["--turgor-pa", "-1"], "--turgor-pa must be positive"),
    (["--turgor-pa", "1e300"], "--turgor-pa must be <= 5e+06"),
    (["--cell-bulk-modulus-pa", "nan"], "--cell-bulk-modulus-pa must be a finite number"),
    (["--wall-modulus-pa", "0"], "--wall-modulus-pa must be positive"),
    (["--turgor-pa", "2e6"], "turgor_pa (2e+06) must be below cell_bulk_modulus_pa"),
    (["--wall-modulus-pa", "5e5"], "wall_modulus_pa (500000) must not exceed flesh_modulus_pa"),
    (["--skin-solver", "lbfgs"], "--skin-contact on needs --skin-solver newton"),
    (["--skin-max-faces", "0"], "--skin-max-faces must lie in 80..400000"),
    (["--skin-max-faces", "3"], "the coarsest skin mesh has 80 triangles"),
])
def test_bad_shell_values_get_one_line_errors_before_compute(tmp_path, flags, message, capsys):
    # In this process (the command's `main`, as `python -m wither_cli` calls it; the exit status
    # of a real process is checked below): a new interpreter per flag cost ~4 s of imports each.
    from wither_cli import main

    code = main(["simulate", "--fruit", "grape", "--skin", "shell", *flags, "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and message in lines[0], err
    assert not (tmp_path / "run").exists()


def test_shell_flags_without_the_shell_are_refused(tmp_path):
    r = _wither("simulate", "--skin-thickness", "1e-4", "--out", str(tmp_path / "run"))
    assert r.returncode == 2 and "need --skin shell" in r.stderr
    r = _wither("simulate", "--turgor-pa", "1e5", "--out", str(tmp_path / "run"))
    assert r.returncode == 2 and "need --skin shell" in r.stderr


def test_shell_run_writes_the_relaxed_skin(tmp_path):
    """On the grape's own packaged mesh and skin (no --mesh), the shell refined from its surface."""
    import wither_jax as wj

    out = tmp_path / "grape"
    r = _wither("simulate", "--fruit", "grape", "--days", "6", "--temperature", "28", "--rh", "0.4",
                "--ks", "250", "--save-every", "72", "--skin", "shell", "--skin-edge", "0.0018", "--quiet", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert r.stdout == ""
    summary = json.loads((out / "summary.json").read_text())
    skin = summary["skin"]
    grape = wj.fruit_files("grape")
    assert summary["mesh"]["source"] == "embedded grape" and skin["surface"] == str(grape.surface)
    assert summary["mesh"]["nodes"] == len(wj.load_model(grape.mesh).rest_nodes)
    for key in ("model", "thickness_m", "skin_modulus_pa", "flesh_modulus_pa", "faces", "predicted_wavelength_m",
                "predicted_onset_strain", "wavelength_m", "amplitude_m", "mismatch_strain", "solver"):
        assert key in skin
    assert skin["model"] == "shell" and skin["thickness_m"] == pytest.approx(150e-6)
    rows = skin["solver"]["per_row"]
    assert len(rows) == 3 and all(np.isfinite(r["energy_j"]) for r in rows)
    assert all(r["energy_j"] <= r["energy_start_j"] * (1 + 1e-9) for r in rows)  # each relaxation lowers the energy
    assert skin["mismatch_strain"] > skin["predicted_onset_strain"]  # buckled: the skin is past onset
    assert skin["solver"]["all_converged"] and all(r["converged"] and r["lowest_eigenvalue"] >= -1e-6 for r in rows)
    assert skin["amplitude_m"] > 0.1 * skin["thickness_m"]
    # 3 edges a predicted wavelength (5.5 mm over 1.8 mm): the mesh carries it, so it is read.
    assert skin["wavelength_resolved"] and skin["wavelength_m"] > 2 * skin["edge_m"]
    rest = trimesh.load(out / "surface_rest.obj", process=False)
    final = trimesh.load(out / "surface_final.obj", process=False)
    shell = np.load(out / "skin_shell.npz")
    assert len(rest.faces) == len(final.faces) == skin["faces"]
    assert np.array_equal(rest.faces, final.faces) and np.array_equal(rest.faces, shell["faces"])
    assert shell["positions"].shape == (3, len(rest.vertices), 3)
    assert np.allclose(final.vertices, shell["positions"][-1], atol=1e-7)


def test_a_mesh_coarser_than_the_wavelength_reads_none(tmp_path, capsys):
    """80 triangles (22 mm edges) under the apple's ~10 mm wavelength: no mesh pattern can have it, so the run
    reports no wavelength (a reading would be the mesh's own scale) and says why; the rows still relax."""
    from wither_cli import main

    out = tmp_path / "apple"
    code = main(["simulate", "--days", "2", "--save-every", "24", "--skin", "shell", "--skin-max-faces", "80",
                 "--out", str(out)])
    printed = capsys.readouterr().out
    assert code == 0
    skin = json.loads((out / "summary.json").read_text())["skin"]
    assert skin["faces"] == 80 and skin["predicted_wavelength_m"] < 2 * skin["edge_m"]
    rows = skin["solver"]["per_row"]
    assert skin["wavelength_resolved"] is False and skin["wavelength_m"] is None
    assert all(r["converged"] and r["wavelength_resolved"] is False and r["wavelength_m"] is None for r in rows)
    assert all(np.isfinite(r["amplitude_m"]) for r in rows)
    assert "wavelength n/a (finer than the mesh's" in printed
