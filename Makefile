# Every target sets itself up on a fresh machine: system libraries, .venv, the project.
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
ARGS ?=

.PHONY: demo test bench soak setup clean

$(STAMP): pyproject.toml
	scripts/setup-system.sh
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet --editable '.[test,cluster]'
	touch $(STAMP)

setup: $(STAMP)

# Exit code 1 means the demo ran and reported an object not done (see its verdict table):
# the job finished, so make does not call it an error. Bad input (2) still fails.
demo: $(STAMP)
	$(VENV)/bin/grounded demo $(ARGS) || [ $$? -eq 1 ]

test: $(STAMP)
	$(PY) -m pytest -q $(ARGS)

bench: $(STAMP)
	$(PY) -m executor.experiments.bench $(ARGS)

soak: $(STAMP)
	$(PY) -m pytest -q -m slow tests/test_soak.py $(ARGS)

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis .cache
