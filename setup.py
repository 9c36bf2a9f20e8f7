"""The repository's top-level folders ``fem/``, ``modal/`` and ``render/`` install as the
subpackages ``voxmodal.fem``, ``voxmodal.modal`` and ``voxmodal.render`` of one namespace
(``voxmodal`` itself has no ``__init__``): packages are discovered, not listed, and no
top-level ``fem``, ``modal`` or ``render`` is installed. Everything else is in pyproject.toml."""

from setuptools import find_packages, setup

SUBPACKAGES = ("fem", "modal", "render")

setup(
    packages=[f"voxmodal.{name}" for name in find_packages(
        include=[pattern for top in SUBPACKAGES for pattern in (top, f"{top}.*")])],
    package_dir={"voxmodal": "."},
)
