# Set-up and checks; every target works from a fresh clone and can be run again.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
NODE_STAMP := tools/node_modules/.package-lock.json
CHROMIUM   := /usr/bin/chromium

.PHONY: demo test test-latest lock bench clean

# Installs come from the lock files (every package pinned, with hashes), so a release tomorrow
# cannot turn a fresh clone red; `make lock` regenerates them, `make test-latest` tries the newest.
LOCK       := requirements.lock
BUILD_LOCK := requirements-build.lock

# The editable install runs the build step that puts three.js (pinned in tools/package-lock.json)
# into laminate/io/three/ (tools/build_three.py: from tools/node_modules, npm's cache or the registry).
$(STAMP): pyproject.toml $(LOCK) $(BUILD_LOCK) tools/package-lock.json tools/build_three.py
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --require-hashes -r $(BUILD_LOCK)
	$(PY) -m pip install --quiet --require-hashes -r $(LOCK)
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	# An editable install leaves our modules uncompiled, and where PYTHONDONTWRITEBYTECODE is set
	# every command would compile them again at start (~0.1 s); Python still reads a .pyc it finds.
	$(PY) -m compileall -q laminate spm_mechanism
	touch $(STAMP)

# Regenerate the locks from pyproject.toml (needs PyPI); commit both files. The lock holds every
# extra (`all`) and the test tools (`dev`): what `make demo` and `make test` install.
lock:
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet uv
	$(VENV)/bin/uv pip compile pyproject.toml --extra all --extra dev --generate-hashes \
	    --python-version 3.11 --quiet -o $(LOCK)
	printf 'setuptools>=77\nwheel\n' | $(VENV)/bin/uv pip compile - --generate-hashes \
	    --python-version 3.11 --quiet -o $(BUILD_LOCK)

# The newest release of every dependency, in a venv of its own: tells whether the next `make lock`
# is safe and whether pyproject's bounds still hold. Not part of CI.
LATEST := .venv-latest
# setuptools and wheel upgraded too: tests/test_wheel.py builds the wheel with the venv's own backend
test-latest: $(NODE_STAMP) $(CHROMIUM)
	rm -rf $(LATEST)
	$(PYTHON) -m venv $(LATEST)
	$(LATEST)/bin/python -m pip install --quiet --upgrade pip setuptools wheel
	$(LATEST)/bin/python -m pip install --quiet --upgrade --upgrade-strategy eager -e '.[dev]'
	$(LATEST)/bin/python -m pip list --format=freeze > $(LATEST)/versions.txt
	$(LATEST)/bin/python -m pytest -n 2 -q

demo: $(STAMP)
	$(VENV)/bin/laminate build designs/three-link.toml
	@echo "cut files, manifest and overview.png are in output/three-link/"

# The Khronos glTF validator (npm) that the preview tests run on every GLB (NODE_STAMP is set at
# the top: a prerequisite is expanded where its rule is read).

$(NODE_STAMP): tools/package.json tools/package-lock.json
	@if command -v npm >/dev/null 2>&1; then cd tools && npm ci --no-audit --no-fund; \
	else echo "npm not found: the glTF validator test is skipped outside CI"; fi

# Debian's chromium: the viewer page tests draw `laminate view` pages in it (headless, SwiftShader WebGL).

$(CHROMIUM):
	@if command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ]; then \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends chromium; \
	else echo "chromium not found (apt-get install chromium as root): the viewer page tests are skipped"; fi

test: $(STAMP) $(NODE_STAMP) $(CHROMIUM)
	$(PY) -m pytest -n 2 -q

bench: $(STAMP)
	@for f in bench/bench_*.py; do echo "== $$f"; $(PY) $$f || exit 1; done

clean:
	rm -rf $(VENV) output/*/
