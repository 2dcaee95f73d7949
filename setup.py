"""Package discovery, so no subpackage can be left out of a wheel: every package below momo_tools/, and the
file-format data in formats/ mapped into the package as momo_tools.formats (everything else is in pyproject.toml)."""

from setuptools import find_packages, setup

setup(
    packages=find_packages(include=["momo_tools", "momo_tools.*"])
    + ["momo_tools.formats"] + [f"momo_tools.formats.{name}" for name in find_packages(where="formats")],
    package_dir={"momo_tools.formats": "formats"},
)
