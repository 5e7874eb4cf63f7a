# The two set-up commands of the README (demo, test). Both create .venv when absent.
VENV    ?= .venv
PY      := $(VENV)/bin/python
CONFIG  ?= configs/paper.yaml
OUT     ?= runs/demo
# CI has 2 cores: one pytest worker each.
WORKERS ?= 2
PYTEST  := $(PY) -m pytest -n $(WORKERS) -q --durations=15

.PHONY: demo test test-slow test-all venv clean

$(VENV)/.installed: pyproject.toml
	@test -x $(PY) || $$(scripts/find-python.sh) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test]'
	@touch $@

venv: $(VENV)/.installed

demo: $(VENV)/.installed  ## fly the default scenario, write trajectory, metrics and figures to $(OUT)
	$(VENV)/bin/cooptele fly $(CONFIG) --out $(OUT)

test: $(VENV)/.installed  ## the default tier: every module, under 10 minutes on 2 cores
	$(PYTEST) -m "not slow" tests

test-slow: $(VENV)/.installed  ## the long checks: Pallas interpreter, multi-process, long flights, float32 lanes
	$(PYTEST) -m slow tests

test-all: test test-slow  ## both tiers, as CI runs them

clean:
	rm -rf $(VENV) runs .cache
