# `make demo` and `make test` build the virtualenv from nothing when it is missing.
SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# The camera's capture process has its own environment: mediapipe 0.10.21 needs numpy < 2.
CAPTURE_VENV ?= .venv-capture
CAPTURE_STAMP := $(CAPTURE_VENV)/.installed

.PHONY: demo test test-slow lint setup capture sysdeps clean

demo: $(STAMP)
	$(BIN)/reactor demo

test: $(STAMP) $(CAPTURE_STAMP)
	$(BIN)/pytest -q

test-slow: $(STAMP)
	$(BIN)/pytest -q -m slow

lint: $(STAMP)
	$(BIN)/ruff check .

setup: $(STAMP)

# Headless OpenGL for MuJoCo's offscreen renderer (EGL via Mesa), and Chromium.
sysdeps:
	@if ! ldconfig -p | grep -q libEGL_mesa; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "installing libegl1 libegl-mesa0 libgl1-mesa-dri for headless rendering"; \
	    DEBIAN_FRONTEND=noninteractive apt-get update -qq && \
	    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libegl1 libegl-mesa0 libgl1-mesa-dri >/dev/null; \
	  else \
	    echo "warning: Mesa EGL not found; install libegl1 libegl-mesa0 libgl1-mesa-dri for video output" >&2; \
	  fi; \
	fi
	@# Headless Chromium: the live view's browser test (tests/test_view.py) and its screenshots.
	@if ! command -v chromium >/dev/null; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "installing chromium for the live view's browser test"; \
	    DEBIAN_FRONTEND=noninteractive apt-get update -qq && \
	    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; \
	  else \
	    echo "warning: chromium not found; the live view's browser test will be skipped" >&2; \
	  fi; \
	fi

$(STAMP): pyproject.toml constraints.txt | sysdeps
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -c constraints.txt -e '.[dev]'
	touch $(STAMP)

capture: $(CAPTURE_STAMP)

$(CAPTURE_STAMP): pyproject.toml capture-constraints.txt
	test -x $(CAPTURE_VENV)/bin/python || $(PYTHON) -m venv $(CAPTURE_VENV)
	$(CAPTURE_VENV)/bin/python -m pip install -q --upgrade pip
	$(CAPTURE_VENV)/bin/python -m pip install -q -c capture-constraints.txt mediapipe numpy scikit-image h5py
	$(CAPTURE_VENV)/bin/python -m pip install -q --no-deps -e .
	touch $(CAPTURE_STAMP)

clean:
	rm -rf $(VENV) $(CAPTURE_VENV) build *.egg-info
