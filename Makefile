# The two commands: `make demo` runs the main job, `make test` runs the test suite.
# Each creates .venv if missing and installs the project with the pins in constraints.txt.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
PIP    := $(PY) -m pip install --disable-pip-version-check -q -c constraints.txt

.PHONY: demo test install install-test test-system bytecode clean

# system packages of the browser, PostgreSQL and rerun-screenshot tests (Debian); installed once, skipped when
# present
TEST_SYSTEM_PKGS := chromium chromium-driver postgresql xvfb mesa-vulkan-drivers

$(VENV)/.installed: pyproject.toml constraints.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) --upgrade pip
	$(PIP) -e '.[fast]'
	touch $@

# an editable install leaves the package uncompiled, and with PYTHONDONTWRITEBYTECODE set (as on this machine)
# every command would compile narrow_road from source again (0.15-0.3 s of each start-up); a cache that exists is
# read even then, so write it as a wheel install would (only stale files are recompiled: ~0.1 s when current)
bytecode: install
	@$(PY) -m compileall -q narrow_road >/dev/null

$(VENV)/.installed-test: $(VENV)/.installed
	$(PIP) -e '.[test]'
	touch $@

install: $(VENV)/.installed
install-test: $(VENV)/.installed-test

demo: install bytecode
	$(VENV)/bin/narrow-road demo

test-system:
	@if command -v chromium >/dev/null 2>&1 && command -v chromedriver >/dev/null 2>&1 \
	    && ls /usr/lib/postgresql/*/bin/initdb >/dev/null 2>&1 && command -v xvfb-run >/dev/null 2>&1 \
	    && ls /usr/share/vulkan/icd.d/*.json >/dev/null 2>&1; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	  echo "installing $(TEST_SYSTEM_PKGS) (browser, PostgreSQL and screenshot tests)"; \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(TEST_SYSTEM_PKGS) >/dev/null) \
	    || echo "warning: could not install $(TEST_SYSTEM_PKGS): those tests will skip"; \
	else echo "note: $(TEST_SYSTEM_PKGS) missing and not root with apt-get: the browser / PostgreSQL / screenshot tests will skip"; fi

test: install-test test-system bytecode
	$(PY) -m pytest -n auto --dist loadfile

clean:
	rm -rf $(VENV) build *.egg-info
