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

# pytest-xdist runs the suite on two workers, a module to each at a time (module fixtures are
# built once); --durations: the log says which tests take CI's time. A larger stack, in case a
# deep trace recurses.
test: sysdeps $(STAMP)
	@ulimit -s 65536 2>/dev/null || true; \
	$(PY) -m pytest -q -n 2 --dist loadfile --durations=15

lint: $(STAMP)
	$(PY) -m pip install --quiet -e ".[dev]"
	$(VENV)/bin/ruff check mjx_tamp envs learn tests benchmarks

# Rebuilds docs/results.md, its plots and the README's results table from benchmarks/results/.
report: $(STAMP)
	$(PY) -m benchmarks.report

clean:
	rm -rf $(VENV) out .pytest_cache
