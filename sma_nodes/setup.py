"""Install script of the ``sma_nodes`` ament_python package."""

import os
from glob import glob

from setuptools import setup

package_name = "sma_nodes"
here = os.path.dirname(os.path.abspath(__file__))
config_files = sorted(
    os.path.relpath(path, here)
    for path in glob(os.path.join(here, package_name, "config", "*.yaml"))
)

setup(
    include_package_data=True,
    package_data={package_name: ["config/*.yaml", "py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", config_files),
    ],
    entry_points={
        "console_scripts": [
            "sma-rig = sma_nodes.cli:main",
            "plant_simulator = sma_nodes.nodes.plant_simulator:main",
            "sma_controller = sma_nodes.nodes.sma_controller:main",
            "identifier = sma_nodes.nodes.identifier_node:main",
            "bag_replay = sma_nodes.nodes.bag_replay:main",
            "campaign = sma_nodes.campaign.campaign_node:main",
            "live_view = sma_nodes.nodes.live_view:main",
        ],
    },
)
