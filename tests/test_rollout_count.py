"""Rollouts per solver step: one primal (with the parameters' tangents batched beside it).

`wither_jax.rollout` is wrapped in a counter: ``traces`` counts how often it is
traced, ``runs`` how often a compiled rollout executes (a ``jax.debug.callback``
on its last row: under ``jacfwd`` / ``vmap`` of a ``jvp`` the primal is not
batched, so a rollout with p tangents counts once). Issue 16: the Jacobian used
to trace the rollout twice (``jacfwd(lambda z: (f(z), f(z)))``) and the column
scales and the report ran ``predict`` and ``fitted_rows`` as rollouts of their
own: a 3-step LM fit ran 17 rollouts, now 3 (the solver evaluates the objective
through one compiled program and keeps its evaluations: the column scales' serves
its first step, its last accepted one the report).
"""

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import pytest
import wither_jax as wj

import fitting
from fitting.solvers import _solve

ROOT = Path(__file__).resolve().parents[1]
TARGETS = ROOT / "data_synthetic" / "targets"
TRUTH = json.loads((TARGETS / "truth.json").read_text())["targets"]


@pytest.fixture
def counter(monkeypatch):
    counts = {"traces": 0, "runs": 0}
    original = wj.rollout

    def bump(_):
        counts["runs"] += 1

    def counted(*args, **kwargs):
        counts["traces"] += 1
        final, curve = original(*args, **kwargs)
        jax.debug.callback(bump, curve.observables.mass_kg[-1])
        return final, curve

    jax.clear_caches()  # compiled programs of other tests hold the uncounted rollout
    monkeypatch.setattr(wj, "rollout", counted)

    def read():
        jax.effects_barrier()
        out = dict(counts)
        counts.update(traces=0, runs=0)
        return out

    yield read
    jax.clear_caches()


@pytest.fixture(scope="module")
def problem():
    model = wj.load_model(ROOT / "data_synthetic" / "meshes" / "sphere_r35mm_1k.node")
    t = TRUTH["sphere_mass_physical"]
    params = wj.make_params(model, wj.load_fruit("apple"), dt=86400.0, temperature=t["temperature"], rh=t["rh"],
                            dtype="float64")
    target = fitting.load_curve(TARGETS / "sphere_mass_physical.csv")
    return model, params, target


def test_one_rollout_per_lm_step_and_per_report(counter, problem):
    model, params, target = problem
    space = fitting.ParameterSpace.create(("ks", "diffusivity"), params, None, None)
    objective = fitting.curves.CurveObjective.create(model, params, target, space)
    data = fitting.curves.curve_data(target, params.dt.dtype)

    ev = _solve.evaluate(objective, jnp.zeros(space.size), data, "fwd")
    jax.block_until_ready(ev)
    c = counter()
    assert c["traces"] >= 1, "the counter did not see the rollout"
    assert c["runs"] == 1, c  # residuals, Jacobian (2 tangents), prediction and rows: one rollout

    res = _solve.solve(objective, data, method="lm", max_steps=3, scale_columns=False)
    c = counter()
    assert res.num_steps == 3
    assert c["runs"] == res.num_steps, c  # one linearisation per step, the final loss from the solver's state

    rep = fitting.fit_curve(model, params, target, "ks,diffusivity", solver=fitting.SolverOptions(max_steps=3))
    c = counter()
    # The column scales' Jacobian is the first step's, and the report's the solver's at its last accepted step.
    assert c["runs"] == rep.stats["num_steps"], c


def test_a_curve_fit_traces_the_rollout_once(counter, problem):
    # The solver's loop calls the objective's compiled Jacobian back from the host: the
    # rollout is traced (and compiled) once, for the column scales, the solver and the
    # report alike; it used to be compiled once more inside the solver's loop.
    model, params, target = problem
    rep = fitting.fit_curve(model, params, target, "ks,diffusivity", solver=fitting.SolverOptions(max_steps=4))
    c = counter()
    assert rep.stats["num_steps"] >= 2
    assert c["traces"] == 1, c
    assert c["runs"] == rep.stats["num_steps"], c
