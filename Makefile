# Two entry points for a fresh machine: `make demo` (the main job on built-in data) and
# `make test`. Both create .venv and install the package on first use.
VENV ?= .venv
PY := $(VENV)/bin/python
export NO_ALBUMENTATIONS_UPDATE := 1
export PYTHONHASHSEED := 0

.PHONY: install demo test test-all clean

$(VENV)/.installed: pyproject.toml
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e ".[dev]"
	touch $@

install: $(VENV)/.installed

# the slow learning tests (-m slow, a third of the suite's time) run in CI (CI=true, .ci/run) and on demand
# (make test-all); make test skips them so that it stays under 10 minutes on two cores
test: install
	$(PY) -m pytest -q $(if $(filter true,$(CI)),,-m "not slow")

test-all: install
	$(PY) -m pytest -q

demo: install
	$(PY) -m windowcount.pipelines.demo

clean:
	rm -rf outputs multirun demo_out
