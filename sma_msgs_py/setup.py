"""Install script of the ``sma_msgs_py`` ament_python package."""

from setuptools import setup

package_name = "sma_msgs_py"

setup(
    package_data={package_name: ["py.typed"]},  # its annotations are for its users' type checkers
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    entry_points={
        "console_scripts": [],
    },
)
