# Two commands on a fresh Debian machine: `make demo` and `make test`.
# Each one installs what it needs (system packages, .venv, editable install) and is quick
# when already set up.
VENV      := .venv
PY        := $(VENV)/bin/python
STAMP     := $(VENV)/.voxmodal-installed
# xvfb and chromium: the live window's and the live page's tests open them for real
SYS_PKGS  := python3-petsc4py python3-slepc4py python3-venv libopenblas0-pthread openmpi-bin \
             libgl1 libxrender1 libosmesa6 xvfb chromium
SUDO      := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
PETSC_DIR := /usr/lib/petscdir/petsc3.18/x86_64-linux-gnu-real
SLEPC_DIR := /usr/lib/slepcdir/slepc3.18/x86_64-linux-gnu-real
OUT       ?= out

.PHONY: demo test test-slow lint bench figures setup clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	@dpkg -s $(SYS_PKGS) >/dev/null 2>&1 || { \
	  echo ">> installing system packages: $(SYS_PKGS)"; \
	  $(SUDO) apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq $(SYS_PKGS) >/dev/null; }
	@[ -x $(PY) ] || /usr/bin/python3 -m venv --system-site-packages $(VENV)
	@# Debian's petsc4py/slepc4py .pth files look for PETSC_DIR/SLEPC_DIR (or the -dev packages).
	@printf 'import os, sys; os.environ.setdefault("PETSC_DIR", "%s"); os.environ.setdefault("SLEPC_DIR", "%s"); [sys.path.append(p) for p in ("%s/lib/python3/dist-packages", "%s/lib/python3/dist-packages") if p not in sys.path]\n' \
	  $(PETSC_DIR) $(SLEPC_DIR) $(PETSC_DIR) $(SLEPC_DIR) \
	  > "$$($(PY) -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')/00-voxmodal-petsc.pth"
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev]'
	@touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/voxmodal demo --out $(OUT)

test: $(STAMP)
	$(PY) -P -m pytest -q -m "not slow"

test-slow: $(STAMP)
	$(PY) -P -m pytest -q -m slow

lint: $(STAMP)
	$(VENV)/bin/ruff check .

bench: $(STAMP)
	$(PY) benchmarks/run_all.py

# The README's pictures.
FIG := benchmarks/results/figures
figures: $(STAMP)
	$(VENV)/bin/voxmodal render --what wireframe --view xy --out $(FIG)
	$(VENV)/bin/voxmodal render --what static modes --simulate 4 --show 2 --forces 0 250 500 750 1000 --out $(FIG)
	$(VENV)/bin/voxmodal render --what volume --simulate 2 --show 1 --out $(FIG)
	$(PY) benchmarks/live_pictures.py
	$(PY) benchmarks/nonlinear_pictures.py

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache
