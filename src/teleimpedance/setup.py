"""Python package setup.

Under catkin (``catkin_python_setup``) the metadata comes from package.xml. Without ROS the same
file installs the ROS-free parts with pip (``pip install src/teleimpedance``), e.g. the dataset
export on a machine that only has rosbags and numpy.
"""

from setuptools import find_packages, setup

ENTRY_POINTS = {
    "console_scripts": [
        "teleimpedance-export = teleimpedance.export.cli:main",
        "teleimpedance-plot = teleimpedance.export.plot:main",
        "teleimpedance-replay = teleimpedance.export.replay:main",
        "teleimpedance-check-impedance = teleimpedance.analysis.impedance_check:main",
    ]
}

try:
    from catkin_pkg.python_setup import generate_distutils_setup

    kwargs = generate_distutils_setup(packages=find_packages("src"), package_dir={"": "src"})
except ImportError:  # no ROS: plain setuptools
    kwargs = {
        "name": "teleimpedance",
        "version": "0.1.0",
        "packages": find_packages("src"),
        "package_dir": {"": "src"},
    }

setup(entry_points=ENTRY_POINTS, **kwargs)
