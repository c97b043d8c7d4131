# wither-jax: `make demo` installs and runs the embedded apple; `make test` runs the tests.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
OUT    ?= out
export PYOPENGL_PLATFORM ?= egl

.PHONY: install demo test check validate bench docs clean system-deps

# Headless OpenGL (Mesa EGL) for pyrender; installed from Debian only if missing.
system-deps:
	@if ! ldconfig -p 2>/dev/null | grep -q 'libEGL.so.1'; then \
	  echo "installing Mesa EGL (libegl1 libegl-mesa0 libgl1-mesa-dri)"; \
	  if [ "$$(id -u)" = 0 ]; then apt-get update -qq && apt-get install -y -qq libegl1 libegl-mesa0 libgl1-mesa-dri libgl1; \
	  else sudo apt-get install -y -qq libegl1 libegl-mesa0 libgl1-mesa-dri libgl1; fi; \
	fi

# uv (Astral's installer, from PyPI) resolves the same versions as pip from pyproject.toml and
# installs them in half the time (a fresh clone here: 30 s against 64 s); pip if uv fails. Bytecode
# compiled at install, as pip does: where PYTHONDONTWRITEBYTECODE is set no process could cache it.
# data_synthetic (the tests', benchmarks' and notebooks' assets and peers) is a development package of its
# own (data_synthetic/pyproject.toml), installed beside wither-jax here and never in its wheel.
$(STAMP): pyproject.toml data_synthetic/pyproject.toml | system-deps
	$(PYTHON) -m venv $(VENV)
	( $(PY) -m pip install -q uv && $(PY) -m uv pip install -q --compile-bytecode --python $(PY) -e '.[test]' -e ./data_synthetic ) || \
	  ( $(PY) -m pip install -q --upgrade pip && $(PY) -m pip install -q -e '.[test]' -e ./data_synthetic )
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/wither simulate --out $(OUT)/apple --overwrite
	@if $(VENV)/bin/wither render --help >/dev/null 2>&1; then \
	  $(VENV)/bin/wither render $(OUT)/apple --out $(OUT)/apple_render --gif --cutaway --overwrite; \
	fi
	$(VENV)/bin/wither simulate --fruit grape --days 12 --temperature 28 --rh 0.4 \
	  --ks 290 --skin shell --skin-edge 0.0008 --save-every 72 --out $(OUT)/raisin --overwrite
	$(VENV)/bin/wither render $(OUT)/raisin --out $(OUT)/raisin_render --gif --size 384 --overwrite
	$(VENV)/bin/wither simulate --days 30 --temperature 25 --rh 0.3 --skin shell --skin-max-faces 5120 --save-every 120 \
	  --out $(OUT)/apple_shrivel --overwrite
	$(VENV)/bin/wither render $(OUT)/apple_shrivel --out $(OUT)/apple_shrivel_render --size 384 --overwrite
	@echo
	@echo "Grape -> raisin (12 days, 28 C, 40 % RH, elastic skin shell): $(OUT)/raisin_render/ (contact_sheet.png, timelapse.gif)"
	@echo "Apple shrivelling (30 days, 25 C, 30 % RH, 9 % of its mass: the flesh softens with turgor): $(OUT)/apple_shrivel_render/"
	@echo "Outputs of the embedded apple (30 days, 20 C, 60 % RH):"
	@echo "  run:     $(OUT)/apple/   (curve.csv, summary.json, curves.png, frames.npz, surface_final.obj)"
	@if [ -d $(OUT)/apple_render ]; then echo "  renders: $(OUT)/apple_render/  (before/after images, time-lapse GIF, cut-away)"; fi

# make test: everything but the long validations (two workers, each module's fixtures built once;
# ~8-11 min with the install on 2 cores, fresh clones (2026-12-25: 8 min 21 s at 12:39, 10 min 52 s at 13:15 on a slower hour; goal <= 10 min);
# make validate: the long validations (slow-marked, ~10-15 min with two workers: docs/validation.md);
# make check: the quick unit tests, for development (<= 2 min).
test: $(STAMP)
	$(PY) -m pytest -q -n 2 --dist loadscope --no-loadscope-reorder -m "not slow"

validate: $(STAMP)
	$(PY) -m pytest -q -n 2 --dist loadscope --no-loadscope-reorder -m slow -rxX

CHECK_TESTS := layering ruff packaging atomic_write docs model parameter_table jaxtyping_hook transpiration diffusion crank camera soft_target \
	uncertainty fit_targets shell_mesh shell_measure tetgen skin_geometry wrinkle_map fruit_presets polar
check: $(STAMP)
	$(PY) -m pytest -q -n 2 $(foreach t,$(CHECK_TESTS),tests/test_$(t).py)

# make docs: the HTML site in site/ (mkdocs.yml), the notebooks executed with their figures (a few
# minutes; tests/test_docs.py builds it --strict without running them).
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 WITHER_DOCS_EXECUTE=true $(PY) -m mkdocs build --strict

bench: $(STAMP)
	$(PY) -m pip install -q -e '.[bench]'
	for b in benchmarks/bench_*.py; do $(PY) $$b --quick || exit 1; done

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache site
