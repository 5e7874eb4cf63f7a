# The two set-up commands of the README. Both create .venv when absent.
VENV    ?= .venv
PY      := $(VENV)/bin/python
CONFIG  ?= configs/paper.yaml
OUT     ?= runs/demo
# CI has 2 cores: one pytest worker each.
WORKERS ?= 2

.PHONY: demo test venv clean

$(VENV)/.installed: pyproject.toml
	@test -x $(PY) || $$(scripts/find-python.sh) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test]'
	@touch $@

venv: $(VENV)/.installed

demo: $(VENV)/.installed  ## fly the default scenario, write trajectory, metrics and figures to $(OUT)
	$(VENV)/bin/cooptele fly $(CONFIG) --out $(OUT)

test: $(VENV)/.installed  ## the whole test suite
	$(PY) -m pytest -n $(WORKERS) -q --durations=15 tests

clean:
	rm -rf $(VENV) runs
