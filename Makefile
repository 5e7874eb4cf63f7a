# The two set-up commands of the README (demo, test). Both create .venv when absent.
VENV    ?= .venv
PY      := $(VENV)/bin/python
CONFIG  ?= configs/paper.yaml
OUT     ?= runs/demo
# CI has 2 cores: one pytest worker each.
WORKERS ?= 2
PYTEST  := $(PY) -m pytest -n $(WORKERS) -q --durations=15

# What rendering (EGL, Mesa's software GL) and the report's browser test (Chromium) need
# from the system, as Debian packages.
SYSTEM_PACKAGES ?= libegl1 libgl1-mesa-dri libegl-mesa0 chromium

.PHONY: demo test test-slow test-all venv system-deps clean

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

system-deps:  ## as root, Debian: the system libraries of cooptele render and the browser test
	apt-get update -qq
	DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $(SYSTEM_PACKAGES) > /dev/null

clean:
	rm -rf $(VENV) runs .cache
