# Two commands on a fresh machine:
#   make demo       - the main job: end-to-end demo (install included)
#   make test       - the whole test suite (install included), what CI runs: budget 8 minutes
#                     (6.5 measured with 2 workers on 2 cores, one of them busy with training)
#   make test-fast  - the fast tier, every test not marked slow (a quarter of the test time):
#                     about 2 minutes the same way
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
