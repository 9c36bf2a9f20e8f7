"""The repository's top-level folders ``fem/``, ``modal/`` and ``render/`` install as the
subpackages ``voxmodal.fem``, ``voxmodal.modal`` and ``voxmodal.render`` of one namespace
(``voxmodal`` itself has no ``__init__``): packages are discovered, not listed, and no
top-level ``fem``, ``modal`` or ``render`` is installed. Everything else is in pyproject.toml."""

from setuptools import find_namespace_packages, setup

SUBPACKAGES = ("fem", "modal", "render")

setup(
    # namespace discovery also takes data-only folders (render/app/scenes) as packages
    packages=[f"voxmodal.{name}" for name in find_namespace_packages(
        include=[pattern for top in SUBPACKAGES for pattern in (top, f"{top}.*")],
        exclude=["*__pycache__"])],
    package_dir={"voxmodal": "."},
)
