# The two README commands: `make demo` and `make test`. Both create or refresh .venv first.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
export MUJOCO_GL ?= egl
export XLA_FLAGS ?= --xla_force_host_platform_device_count=2

.PHONY: venv sysdeps demo test lint report clean

# Headless rendering needs EGL with Mesa's software rasteriser (Debian packages); installed when
# missing and apt-get is usable (root), otherwise the command to run is printed.
GL_PKGS := libegl1 libgl1 libegl-mesa0 libgl1-mesa-dri
sysdeps:
	@if dpkg -s $(GL_PKGS) >/dev/null 2>&1; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	  echo "installing $(GL_PKGS) for offscreen rendering"; \
	  DEBIAN_FRONTEND=noninteractive apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(GL_PKGS) >/dev/null; \
	else echo "warning: rendering needs: sudo apt-get install $(GL_PKGS)"; fi

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test]"
	touch $(STAMP)

venv: $(STAMP)

demo: sysdeps $(STAMP)
	$(VENV)/bin/mjx-tamp demo --out out

# The MJX modules run in a process of their own: late in one long process, XLA's compile (or
# serialisation) of the big MJX rollout segfaulted, three times in cold-cache runs, in whichever
# MJX module came after most of the suite. A larger stack, in case it is recursion. The two
# processes run side by side (one is mostly XLA compiles, the other rollouts and host-side
# checks) with a compile cache each, since JAX writes cache entries in place; the MJX log is
# printed when both are done. --durations: the log says which tests take CI's time.
# The same kind of segfault, in JAX's cache write (compilation_cache.put_executable_and_time),
# then killed the main process late in its run, in test_selfplay, in every run with one more
# compile-heavy test before it (the module alone passes): so the main modules run as
# two processes, one after the other, the learning modules in the second.
MJX_TESTS = tests/test_rollout.py tests/test_backend_agreement.py tests/test_sim_agreement.py
LEARN_TESTS = tests/test_induction.py tests/test_learned_sampler.py tests/test_learning.py \
	tests/test_evaluate.py \
	tests/test_selfplay.py

test: sysdeps $(STAMP)
	@ulimit -s 65536 2>/dev/null || true; \
	MJX_TAMP_TEST_CACHE_PART=mjx $(PY) -m pytest -q --durations=8 $(MJX_TESTS) \
		> .mjx-tests.log 2>&1 & mjx=$$!; \
	$(PY) -m pytest -q --durations=10 $(addprefix --ignore=,$(MJX_TESTS) $(LEARN_TESTS)); \
		rest=$$?; \
	$(PY) -m pytest -q --durations=5 $(LEARN_TESTS) || rest=1; \
	wait $$mjx; mjx_rc=$$?; \
	echo "---- the MJX modules (run beside the above; log: .mjx-tests.log) ----"; \
	cat .mjx-tests.log; \
	test $$rest -eq 0 && test $$mjx_rc -eq 0

lint: $(STAMP)
	$(PY) -m pip install --quiet -e ".[dev]"
	$(VENV)/bin/ruff check mjx_tamp envs learn tests benchmarks

# Rebuilds docs/results.md, its plots and the README's results table from benchmarks/results/.
report: $(STAMP)
	$(PY) -m benchmarks.report

clean:
	rm -rf $(VENV) out .pytest_cache .mjx-tests.log
