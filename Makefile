# Top-level entry points (docs/spec.md, section 6). Everything runs in the project's own venv.
# PYTHON_BOOT: the CPython (3.11 to 3.13, pyproject.toml's requires-python) the venv is made with,
# a command or a path; a name that does not run (a pyenv shim of a version not selected) is looked
# up under ~/.pyenv/versions. VENV: where (e.g. `make fmus PYTHON_BOOT=python3.13 VENV=.venv313`).
PYTHON_BOOT ?= python3.11
VENV        ?= .venv
BOOT         = $(shell $(PYTHON_BOOT) -c 'import sys; print(sys.executable)' 2>/dev/null || \
                 ls -d $${PYENV_ROOT:-$$HOME/.pyenv}/versions/*/bin/$(PYTHON_BOOT) 2>/dev/null | tail -1)
PY          := $(VENV)/bin/python
VENV_STAMP  := $(VENV)/.installed-stamp

.PHONY: venv fmus run test bench mutation clean

venv: $(VENV_STAMP)

# Re-installed only when pyproject.toml or a compiled module's source changes (the block kernels,
# components/hsvl1/_*.pyx and the .pxi they include; the master's macro step; or the venv is
# missing); the editable install builds them in place.
$(VENV_STAMP): pyproject.toml $(wildcard components/hsvl1/_*.pyx components/hsvl1/_*.pxi) \
               cosim/engine/_fmi_step.pyx cosim/engine/_direct_loop.pyx
	@test -x $(PY) || test -n "$(BOOT)" || { echo "make venv: no Python '$(PYTHON_BOOT)' (set PYTHON_BOOT to a CPython 3.11-3.13)" >&2; exit 2; }
	test -x $(PY) || $(BOOT) -m venv $(VENV)
	$(PY) -m pip install -e ".[test]"
	touch $@

# Builds build/fmus/<ModelName>.fmu (only what changed) and build/HypersonicL1.ssp, validates all.
fmus: venv
	$(PY) build_fmus.py

# The six scenarios x two controllers into results/, then the design report (results/design.md,
# computed from the design and from the metrics just written: cosim/study/design_report.py).
run: fmus
	$(VENV)/bin/hsvl1-cosim run --out results
	$(VENV)/bin/hsvl1-cosim report results

# The gates first: lint (ruff: [tool.ruff]), types (mypy: [tool.mypy]) and the layer contract of
# cosim/ (import-linter: [tool.importlinter], all in pyproject.toml); then the whole suite (slow
# tests included; they are marked `slow` for `pytest -m "not slow"` by hand).
test: fmus
	$(PY) -m ruff check .
	$(PY) -m mypy
	$(VENV)/bin/lint-imports
	$(PY) -m pytest

# results/performance.md, then what each hand-written piece of infrastructure buys on the
# whole-process time (benchmarks/infra_ab.py: A/B-interleaved processes, medians and ratios).
bench: fmus
	$(PY) benchmarks/run_benchmarks.py
	$(PY) benchmarks/infra_ab.py --out build/bench/infra_ab.md

# Mutation testing, slow and by hand (not part of `make test`): mutmut 2 (the `mutation` extra)
# changes the vehicle, the scenario processes and the metrics IN PLACE, one mutant at a time (leave
# the tree alone meanwhile), and runs the tests that cover each (tests/mutation/mutmut_config.py);
# then lists the survivors (`.venv/bin/mutmut show ID` shows one). About 20-30 minutes.
mutation: fmus
	$(PY) -m pip install -e ".[mutation]"
	-PYTHONPATH=tests/mutation $(VENV)/bin/mutmut run --simple-output --tests-dir tests \
	  --paths-to-mutate "$$($(PY) tests/mutation/mutmut_config.py modules)" \
	  --runner "$$($(PY) tests/mutation/mutmut_config.py)"
	PYTHONPATH=tests/mutation $(VENV)/bin/mutmut results

clean:
	rm -rf build .pytest_cache .hypothesis
	find . -path ./$(VENV) -prune -o -name __pycache__ -type d -exec rm -rf {} +
