# One command each: `make demo` runs a small end-to-end case, `make test` the test suite.
# Both create the virtual environment on first use.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test lint bench readme-numbers clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test]'
	touch $(STAMP)

# A small end-to-end calibration: a tiny-scale 3-factor Box-Behnken campaign against a
# synthetic lab (hidden known parameters), RSMs, desirability, verification runs, and the
# Table 10 analogue; report in demo_out/report.md. Re-running resumes from demo_out/.
demo: $(STAMP)
	$(VENV)/bin/jaxdem calibrate calibration/data/campaign_tiny.toml -o demo_out

# The suite runs in one worker per core (TEST_WORKERS=0 runs it in this process); each test
# file stays on one worker so that its module fixtures compile once.
TEST_WORKERS ?= auto

test: $(STAMP)
	$(VENV)/bin/ruff check .
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadfile

lint: $(STAMP)
	$(VENV)/bin/ruff check .

bench: $(STAMP)
	$(PY) -m benchmarks.b1 --seed 0 --json

# Regenerate the tables of numbers in calibration/README.md (a test checks they are current).
readme-numbers: $(STAMP)
	$(PY) -m calibration.readme_numbers --write

clean:
	rm -rf $(VENV) .pytest_cache
