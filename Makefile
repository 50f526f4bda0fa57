# Two commands on a fresh machine:
#   make demo       - the main job: end-to-end demo (install included)
#   make test       - the whole test suite (install included), what CI runs: about 5 minutes on 2 cores
#   make test-fast  - the fast tier, every test not marked slow: about 2 minutes
.PHONY: demo test test-fast install bench clean
VENV := .venv
PY := $(VENV)/bin/python

install:
	bash scripts/setup_env.sh

demo: install
	$(VENV)/bin/coordar demo --out out/demo

test: install
	$(PY) -m pytest -n 2 tests

test-fast: install
	$(PY) -m pytest -n 2 -m "not slow" tests

bench: install
	bash scripts/measure_all.sh

clean:
	rm -rf out .pytest_cache
