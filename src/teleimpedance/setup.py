"""Python package setup, for two callers.

catkin (``catkin_python_setup`` in CMakeLists.txt) runs this file through ``runpy`` with a mock
``setup()`` that only reads the version and the package layout (from package.xml, via catkin_pkg).
pip builds from pyproject.toml (all metadata, dependencies, extras, console scripts) and runs
this file as ``__main__`` for the package layout only: the code under ``src/`` and the node YAML
files of ``config/`` as the package data ``teleimpedance/config/*.yaml``, where
:func:`teleimpedance.config_files.config_file` finds them when there is no source tree.
"""

from setuptools import find_packages, setup

PACKAGES = find_packages("src")
PACKAGE_DIR = {"": "src"}

if __name__ == "__main__":  # pip / setuptools (PEP 517)
    setup(
        packages=[*PACKAGES, "teleimpedance.config"],
        package_dir={**PACKAGE_DIR, "teleimpedance.config": "config"},
        package_data={"teleimpedance.config": ["*.yaml"]},
    )
else:  # catkin's interrogation of setup.py
    from catkin_pkg.python_setup import generate_distutils_setup

    setup(**generate_distutils_setup(packages=PACKAGES, package_dir=PACKAGE_DIR))
