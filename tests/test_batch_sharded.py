"""Sharding: 2 forced host devices give the unsharded results; 2 processes on localhost
(jax.distributed over JAX's CPU collectives, loopback only) share the chunks."""

import json
import os
import socket
import subprocess
import sys
import textwrap

import numpy as np

from wither_jax.batch import load_curves, read_table

SPEC = {"method": "grid", "steps": 4, "save_every": 2, "dtype": "float64",
        "parameters": {"ks": [10.0, 20.0, 30.0], "rh": [0.5, 0.8], "loss_multiplier": [1.0]}}


def _env(**extra):
    env = dict(os.environ, JAX_PLATFORMS="cpu", **extra)
    env.pop("XLA_FLAGS", None)
    env.update(extra)
    return env


SHARDED = textwrap.dedent("""
    import json, sys
    import jax
    jax.config.update("jax_enable_x64", True)
    import numpy as np
    from wither_jax.batch import batch_params, default_inner, local_mesh, parse_sweep, run_batch
    import wither_jax as wj
    assert len(jax.devices()) == 2, jax.devices()
    sweep = parse_sweep(json.loads(sys.argv[1]))
    model, _ = wj.load_default_apple()
    ids = np.arange(5)  # odd: padded to 6 for two devices
    p = batch_params(model, sweep, ids)
    one = run_batch(model, p, sweep.run_seed(ids), sweep.n_steps, sweep.save_every, mesh=local_mesh(jax.devices()[:1]))
    two = run_batch(model, p, sweep.run_seed(ids), sweep.n_steps, sweep.save_every, mesh=local_mesh())
    # The CPU default scans single runs; vmapped shards and vmapped groups must agree.
    assert default_inner(local_mesh()) == 1
    vmapped = run_batch(model, p, sweep.run_seed(ids), sweep.n_steps, sweep.save_every, mesh=local_mesh(), inner=None)
    grouped = run_batch(model, p, sweep.run_seed(ids), sweep.n_steps, sweep.save_every, mesh=local_mesh(), inner=3)
    for k in one:
        np.testing.assert_allclose(two[k], one[k], rtol=1e-12, err_msg=k)
        np.testing.assert_allclose(vmapped[k], one[k], rtol=1e-12, err_msg=k)
        np.testing.assert_allclose(grouped[k], one[k], rtol=1e-12, err_msg=k)
    print("OK", one["volume_m3"].shape)
""")


def test_two_forced_devices_equal_one():
    r = subprocess.run([sys.executable, "-c", SHARDED, json.dumps(SPEC)], capture_output=True, text=True, timeout=85,
                       env=_env(XLA_FLAGS="--xla_force_host_platform_device_count=2"))
    assert r.returncode == 0, r.stderr[-3000:]
    assert "OK (5, 3)" in r.stdout


WORKER = textwrap.dedent("""
    import json, sys
    import jax
    jax.config.update("jax_enable_x64", True)
    from wither_jax import batch
    spec, out, coordinator, pid = json.loads(sys.argv[1]), sys.argv[2], sys.argv[3], int(sys.argv[4])
    batch.initialize(coordinator, 2, pid)
    assert jax.process_count() == 2 and len(jax.devices()) == 2 and len(jax.local_devices()) == 1
    report = batch.run_sweep(batch.parse_sweep(spec), out, chunk=1, progress=False)
    print("computed", json.dumps(report.computed))
""")


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_two_processes_on_localhost_share_the_chunks(tmp_path):
    out = tmp_path / "out"
    coordinator = f"127.0.0.1:{_free_port()}"
    procs = [
        subprocess.Popen([sys.executable, "-c", WORKER, json.dumps(SPEC), str(out), coordinator, str(pid)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env())
        for pid in (0, 1)
    ]
    outs = []
    try:
        for p in procs:
            outs.append(p.communicate(timeout=80))
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    for p, (so, se) in zip(procs, outs):
        assert p.returncode == 0, se[-3000:]
    computed = [json.loads(so.split("computed", 1)[1]) for so, _ in outs]
    assert computed == [[0, 2, 4], [1, 3, 5]]  # round robin, each its share
    table, curves = read_table(out), load_curves(out)
    np.testing.assert_array_equal(table["run_id"], np.arange(6))  # the union, written by process 0
    assert set(table["chunk"]) == set(range(6)) and set(table["flag"]) == {"ok"}
    procs_of = {int(np.load(out / "chunks" / f"chunk-{c:06d}.npz")["process"]) for c in range(6)}
    assert procs_of == {0, 1}

    # Same numbers as one process computing everything.
    from wither_jax.batch import parse_sweep, run_sweep

    ref = tmp_path / "ref"
    run_sweep(parse_sweep(SPEC), ref, chunk=3, progress=False)
    np.testing.assert_allclose(curves["volume_m3"], load_curves(ref)["volume_m3"], rtol=1e-12)
    np.testing.assert_allclose(table["mass_kg"], read_table(ref)["mass_kg"], rtol=1e-12)
