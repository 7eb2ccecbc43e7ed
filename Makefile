# ActFormer Lab developer tasks. `make run` opens the app, `make test` runs every check.

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# Xvfb (+ xauth for xvfb-run), the xcb libraries Qt's xcb platform loads, and Mesa's
# software OpenGL (GLX under Xvfb, EGL when VTK renders off-screen without a display).
SYSTEM_PACKAGES := xvfb xauth libxcb-icccm4 libxcb-keysyms1 libxcb-image0 libxcb-render-util0 \
	libxcb-xinerama0 libxcb-shape0 libxkbcommon-x11-0 libxcb-cursor0 \
	libgl1 libgl1-mesa-dri libegl1 libegl-mesa0
SOURCES := core app cli viewers bench tests $(wildcard main.py)

.PHONY: venv run test lint format system-deps clean

venv: $(STAMP)

# torch goes in first, on its own, so pip settles on the CPU wheel found on disk
# (torch==2.13.0 also matches 2.13.0+cpu) before resolving everything else.
$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade pip
	$(BIN)/python -m pip install torch==2.13.0
	$(BIN)/python -m pip install -e '.[dev]'
	touch $@

run: venv
	$(BIN)/python main.py

# Xvfb and the xcb libraries Qt needs, installed only when missing and when we may.
system-deps:
	@if command -v Xvfb >/dev/null 2>&1; then \
		exit 0; \
	elif ! command -v apt-get >/dev/null 2>&1; then \
		echo "note: Xvfb is missing and apt-get is not available; GUI tests run with QT_QPA_PLATFORM=offscreen"; \
	elif [ "$$(id -u)" = 0 ]; then \
		apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends $(SYSTEM_PACKAGES); \
	elif sudo -n true 2>/dev/null; then \
		sudo apt-get update && sudo DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends $(SYSTEM_PACKAGES); \
	else \
		echo "note: Xvfb is missing; install it with: sudo apt-get install $(SYSTEM_PACKAGES)"; \
	fi

lint: venv
	$(BIN)/ruff check $(SOURCES)
	$(BIN)/ruff format --check $(SOURCES)
	$(BIN)/lint-imports

format: venv
	$(BIN)/ruff check --fix $(SOURCES)
	$(BIN)/ruff format $(SOURCES)

# One pytest-xdist worker per core, each test file on one worker (its module fixtures
# built once); tests/conftest.py gives each worker one torch thread. The 15 slowest tests
# are listed at the end (where the suite's time goes).
PYTEST := $(BIN)/python -m pytest -n auto --dist loadfile --durations=15

test: venv system-deps lint
	@if command -v xvfb-run >/dev/null 2>&1; then \
		xvfb-run -a -s "-screen 0 1280x1024x24" $(PYTEST); \
	else \
		QT_QPA_PLATFORM=offscreen $(PYTEST); \
	fi

# Build outputs and tool caches; the virtualenv stays (`rm -rf .venv` to rebuild it).
clean:
	rm -rf build dist *.egg-info .pytest_cache .ruff_cache .hypothesis .import_linter_cache
	find . -path ./.venv -prune -o -name __pycache__ -type d -prune -exec rm -rf {} +
