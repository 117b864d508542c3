# envdream: `make augment` builds a dataset, `make test` checks the project.
PROFILE ?= default
OUT ?= data/runs/$(PROFILE)
ARGS ?=
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.stamp-$(shell cat requirements.txt pyproject.toml | sha256sum | cut -c1-16)

.PHONY: setup augment qa validate test bench smoke clean

setup: $(STAMP)

# The stamp is keyed on the requirements: a rerun with nothing changed does nothing.
$(STAMP): requirements.txt pyproject.toml scripts/system-deps.sh
	@bash scripts/system-deps.sh
	@test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.txt
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	@rm -f $(VENV)/.stamp-*
	@touch $@

augment: setup
	$(PY) -m pipeline.cli run --profile $(PROFILE) --out $(OUT) $(ARGS)

qa: setup
	$(PY) -m pipeline.cli qa --out $(OUT)

# Trains the agents on a finished dataset (make augment first), then redoes the QA report with
# its validation section. AGENTS=envdrop,vlnbert trains only those (default: all of them).
validate: setup
	$(PY) -m pipeline.cli run --profile $(PROFILE) --out $(OUT) --stages views,validate,qa \
	  $(if $(AGENTS),--set 'validation.agents=[$(AGENTS)]') $(ARGS)

# One pytest-xdist worker per core (TEST_WORKERS=1 runs in one process); tests/conftest.py keeps
# the files that share a session fixture on one worker and starts the slowest first.
TEST_WORKERS ?= $(shell nproc 2>/dev/null || echo 1)
test: setup
	@bash scripts/system-deps.sh test
	$(PY) -m pytest -q --durations=10 $(if $(filter-out 1,$(TEST_WORKERS)),-n $(TEST_WORKERS) --dist loadgroup --no-loadscope-reorder)

bench: setup
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements-bench.txt
	$(PY) -m bench.run $(BENCH)

smoke: setup
	$(MAKE) augment PROFILE=tiny OUT=$(OUT:data/runs/default=data/runs/tiny)
	$(MAKE) qa PROFILE=tiny OUT=$(OUT:data/runs/default=data/runs/tiny)

clean:
	rm -rf data/runs .pytest_cache
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
