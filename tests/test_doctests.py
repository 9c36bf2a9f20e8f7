"""Every docstring example of the installed package runs as printed.

The modules are imported by their installed names (``voxmodal.fem.assemble``, ...), as a user
imports them: collecting the source folders as files would import them a second time under
top-level names (``fem.assemble``) that voxmodal does not install.
"""

import doctest
import importlib
import pkgutil
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]

SUBPACKAGES = ("fem", "modal", "render")


def module_names() -> list[str]:
    """Every module under the three subpackages (walked from each one's own folder: the
    namespace ``voxmodal`` of an editable install has no folder to walk)."""
    names = []
    for sub in SUBPACKAGES:
        package = importlib.import_module(f"voxmodal.{sub}")
        names += [package.__name__] + [
            info.name for info in pkgutil.walk_packages(package.__path__, f"{package.__name__}.")]
    return sorted(names)


def test_every_subpackage_is_found():
    names = module_names()
    for sub in ("fem", "modal", "modal.eigen", "modal.dynamics", "modal.nonlinear", "render",
                "render.app"):
        assert f"voxmodal.{sub}" in names
    sources = [p for sub in SUBPACKAGES for p in (ROOT / sub).rglob("*.py")]
    assert len(names) == len(sources)      # every module file is reached, none twice


@pytest.mark.parametrize("name", module_names())
def test_docstring_examples(name):
    module = importlib.import_module(name)
    finder = doctest.DocTestFinder(exclude_empty=True)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS)
    for test in finder.find(module, name):
        runner.run(test)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples failed in {name}"
