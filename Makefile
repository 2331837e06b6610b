# Two commands for a fresh machine: `make run` (the main job) and `make test`.
# Both create .venv and install what they need, torch first as the CPU wheel torch==2.13.0.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
RUN_STAMP := $(VENV)/.installed-run

.PHONY: run test test-slow test-kernels lint docs bench install clean

# What the main job needs: torch, the library and the zoo extra.
$(RUN_STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet torch==2.13.0
	$(PY) -m pip install --quiet -e '.[zoo]'
	touch $(RUN_STAMP)

# Everything the tests, the docs and the sweeps need besides.
$(STAMP): $(RUN_STAMP)
	$(PY) -m pip install --quiet -e '.[zoo,dev,docs,ray]'
	touch $(STAMP)

install: $(STAMP)

run: $(RUN_STAMP)
	$(PY) -m options_rl.zoo.experiment quick -f logs

# The fast tier (one test of each kind); test-slow: the long end-to-end, signal, sweep and
# learning tests; test-kernels: the bit-identity tests under two OpenBLAS kernels and 1 or 2
# torch threads (a result that changes with the kernel fails on any machine). CI runs all three.
test: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy options_rl
	$(PY) -m pytest -q -n 2 -m "not slow"

test-slow: $(STAMP)
	$(PY) -m pytest -q -n 2 -m slow

test-kernels: $(STAMP)
	@if [ -n "$$OPENBLAS_CORETYPE" ]; then \
		echo "test-kernels: this machine sets OPENBLAS_CORETYPE=$$OPENBLAS_CORETYPE; it is kept, so the kernel runs are skipped"; \
	else \
		if grep -qw avx2 /proc/cpuinfo 2>/dev/null; then \
			OPENBLAS_CORETYPE=Haswell $(PY) -m pytest -q -n 2 -m determinism || exit 1; \
		else echo "test-kernels: this CPU has no AVX2, the Haswell kernel is skipped"; fi; \
		if grep -qw avx /proc/cpuinfo 2>/dev/null; then \
			OPENBLAS_CORETYPE=SandyBridge OMP_NUM_THREADS=1 $(PY) -m pytest -q -n 2 -m determinism || exit 1; \
		else echo "test-kernels: this CPU has no AVX, the SandyBridge kernel is skipped"; fi; \
	fi

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy options_rl

# The docs site into site/: the generated tables first checked against docs/results, then
# mkdocs in strict mode (a broken link or a docstring that does not parse fails it).
docs: $(STAMP)
	$(VENV)/bin/options-rl readme-tables --check
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict

bench: $(STAMP)
	$(PY) -m options_rl.zoo.bench env

clean:
	rm -rf $(VENV) logs/*/
