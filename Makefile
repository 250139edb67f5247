# Quick start: `make run` (install, migrate, serve), `make check` (the quick tests), `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
CHROMIUM := /usr/bin/chromium
NGINX := /usr/sbin/nginx

.PHONY: run test check lint bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/python -m app serve

# The browser tests drive Debian's Chromium (Playwright never downloads a browser here).
$(CHROMIUM):
	@if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; \
	else echo "Debian chromium is missing: the browser tests will be skipped"; fi

# The scale-out test and benchmark put Debian's nginx in front of two server processes.
$(NGINX):
	@if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq nginx >/dev/null; \
	else echo "Debian nginx is missing: the scale-out test will be skipped"; fi

# Every test (CI: .ci/run calls it), on two workers; the PostgreSQL tests one at a time.
PYTEST_WORKERS ?= 2
PYTEST := $(BIN)/python -m pytest -q -n $(PYTEST_WORKERS) --dist loadgroup

test: $(STAMP) $(CHROMIUM) $(NGINX)
	$(PYTEST) --durations=15

# The inner loop: everything but the browser, load and slow tests.
check: $(STAMP)
	$(PYTEST) -m "not browser and not load and not slow"

# vulture finds dead code; its paths and the names frameworks call are in pyproject.toml.
lint: $(STAMP)
	$(BIN)/ruff check app planners tests bench docs
	$(BIN)/ruff format --check app planners tests bench docs
	$(BIN)/mypy app planners
	$(BIN)/vulture

bench: $(STAMP) $(NGINX)
	$(BIN)/python -m bench.kinematics
	$(BIN)/python bench/meshes.py
	$(BIN)/python bench/planners.py
	$(BIN)/python bench/viewer.py
	$(BIN)/python bench/first_frame.py
	$(BIN)/python bench/http.py
	$(BIN)/python bench/http.py --processes 2 --participants 200 --databases postgresql
	$(BIN)/python bench/dashboard.py
	$(BIN)/python bench/power.py
	$(BIN)/python bench/observers.py
	$(BIN)/python bench/export.py

clean:
	rm -rf $(VENV) data/cache
