"""Package list for setuptools; everything else is in pyproject.toml.

`avgeom.calib` is the repository's top-level calib/ folder (see [tool.setuptools.package-dir]); its
data are installed, its tool `make_av163.py` is not.
"""

from setuptools import find_packages, setup
from setuptools.command.build_py import build_py

TOOLS = {("avgeom.calib", "make_av163")}


class BuildPy(build_py):
    def find_package_modules(self, package, package_dir):
        return [m for m in super().find_package_modules(package, package_dir) if m[:2] not in TOOLS]


setup(packages=[*find_packages(include=["avgeom*", "stnet*"]), "avgeom.calib"], cmdclass={"build_py": BuildPy})
