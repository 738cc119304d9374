# The two commands a new user needs: `make demo` and `make test`. Both set up .venv first.
PYTHON ?= python3
VENV := .venv
STAMP := $(VENV)/.installed-stamp

.PHONY: demo test test-slow lint bench clean

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --upgrade pip
	$(VENV)/bin/python -m pip install --quiet -c constraints.txt -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/recon demo --out demo-output

# pytest starts its own redis-server on a free port (tests/conftest.py) and stops it after.
# Two pytest workers (one per core; each its own redis and service, one JAX compile cache for
# the run: tests/conftest.py), a test file kept on one worker so its module fixtures are built
# once. `make test` leaves out the tests marked slow (tests/marks.py: the larger zoo samples
# and the float64 twins of the heaviest checks, whose smaller sample and float32 twin it runs):
# the whole suite took 21.3 min from a cold cache on this 2-core machine (829 tests,
# 2026-12-25), over the 15 the guide asks. On fresh clones: bb41294's 803 in 14.2 min (.ci/run)
# and 15.7 (alone, a little later: the machine's pace varies, both workers busy throughout,
# 1.8-1.9 cores); 4d92bf6's 799 in 14.8 min, its `make test-slow` 40 in 9.5, .ci/run 25.4 in
# all. b1af337's and 6efc60a's 803 (the same tests) in 13.5 and 18.0 min, two fresh-clone
# .ci/run an hour apart on an otherwise idle machine: over the limit on a slow hour. The
# next test that compiles a new system's kernels belongs in slow.
# `make test-slow` runs the rest; .ci/run runs both. Most of a test's time is compiling its
# kernels (the first zoo member of a system, p2c2: 28 s, 20 of them compiling; the next
# 4.5 s), so a smaller sample saves less than its share.
# NPROC=1 gives each worker's XLA one intra-op thread (XLA reads NPROC for its pool's size), so
# the two workers do not split every mid-sized loop across both cores against each other:
# four of the heaviest test files 320 -> 245 s on this 2-core machine.
# Compiling is about 40 % of the tests' time (the compiled solver loops, ~0.9 s each, and some
# 8000 eager small-op compiles, ~40 ms each). XLA's older CPU fusion emitter
# (--xla_cpu_use_fusion_emitters=false) compiles a small op in 27 ms instead of 40 but runs the
# compiled loops slower: the whole run took 21.5 min with it and 21.4 without; LLVM at -O0
# (--xla_backend_optimization_level=0) ran two heavy files slower, and
# --xla_llvm_disable_expensive_passes=true no faster (239 s against 238), so none is used.
PYTEST := NPROC=1 $(VENV)/bin/python -m pytest -n 2 --dist loadfile

test: $(STAMP)
	$(VENV)/bin/ruff check .
	$(PYTEST) -m "not slow"

test-slow: $(STAMP)
	$(PYTEST) -m slow

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

bench: $(STAMP)
	$(VENV)/bin/python -m pip install --quiet -c constraints.txt -e '.[dev,bench]'
	$(VENV)/bin/python -m bench all

clean:
	rm -rf $(VENV) demo-output var .pytest_cache
