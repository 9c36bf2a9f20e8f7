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
# Debian's petsc4py/slepc4py .pth files look for PETSC_DIR/SLEPC_DIR (or the -dev packages):
# this line, in a venv's site-packages, sets them and puts their modules on the path.
PETSC_PTH := import os, sys; os.environ.setdefault("PETSC_DIR", "$(PETSC_DIR)"); os.environ.setdefault("SLEPC_DIR", "$(SLEPC_DIR)"); [sys.path.append(p) for p in ("$(PETSC_DIR)/lib/python3/dist-packages", "$(SLEPC_DIR)/lib/python3/dist-packages") if p not in sys.path]
# write_pth VENV: give that venv Debian's PETSc/SLEPc
write_pth = echo '$(PETSC_PTH)' > "$$($(1)/bin/python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')/00-voxmodal-petsc.pth"

.PHONY: demo test test-slow lint docs dist package bench bench-all figures setup constraints clean

setup: $(STAMP)

$(STAMP): pyproject.toml setup.py constraints.txt
	@dpkg -s $(SYS_PKGS) >/dev/null 2>&1 || { \
	  echo ">> installing system packages: $(SYS_PKGS)"; \
	  $(SUDO) apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq $(SYS_PKGS) >/dev/null; }
	@[ -x $(PY) ] || /usr/bin/python3 -m venv --system-site-packages $(VENV)
	@$(call write_pth,$(VENV))
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -c constraints.txt -e '.[dev,docs]'
	@touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/voxmodal demo --out $(OUT)

test: $(STAMP)
	$(PY) -P -m pytest -q -m "not slow"

test-slow: $(STAMP)
	$(PY) -P -m pytest -q -m slow

lint: $(STAMP)
	$(VENV)/bin/ruff check .

# The docs (Sphinx: the user guide, theory, verification, performance, the API from the
# docstrings); warnings are errors.
docs: $(STAMP)
	$(VENV)/bin/sphinx-build -W --keep-going -q -b html docs docs/_build/html

# An sdist, and the wheel built from it, in dist/.
dist: $(STAMP)
	rm -rf dist
	$(PY) -m build -q --outdir dist .

# The wheel as a user gets it: installed into a fresh venv next to PyPI's `modal` (a name
# voxmodal must not take), run from outside the checkout.
PKG_VENV := dist/venv
package: dist
	/usr/bin/python3 -m venv --system-site-packages $(PKG_VENV)
	@$(call write_pth,$(PKG_VENV))
	$(PKG_VENV)/bin/python -m pip install -q -c constraints.txt modal dist/voxmodal-*.whl
	cd "$$(mktemp -d)" && PATH="$(CURDIR)/$(PKG_VENV)/bin:$$PATH" bash $(CURDIR)/.ci/installed

constraints: $(STAMP)
	{ sed -n '1,2p' constraints.txt; $(PY) -m pip freeze --local --exclude-editable; } > constraints.new
	mv constraints.new constraints.txt

bench: $(STAMP)
	$(PY) benchmarks/run_all.py

bench-all: $(STAMP)
	$(PY) benchmarks/run_all.py --all

# The README's pictures.
FIG := benchmarks/results/figures
figures: $(STAMP)
	$(VENV)/bin/voxmodal render --what wireframe --view xy --out $(FIG)
	$(VENV)/bin/voxmodal render --what static modes --simulate 4 --show 2 --forces 0 250 500 750 1000 --out $(FIG)
	$(VENV)/bin/voxmodal render --what volume --simulate 2 --show 1 --out $(FIG)
	$(PY) benchmarks/live_pictures.py
	$(PY) benchmarks/nonlinear_pictures.py
	$(PY) benchmarks/active_pictures.py

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache dist docs/_build
