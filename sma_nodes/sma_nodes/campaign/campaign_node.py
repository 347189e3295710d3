"""``campaign``: the graph campaign as a ROS executable.

    ros2 run sma_nodes campaign --ros-args --params-file paper_params.yaml -p out:=DIR

It reads the campaign keys from its own parameters (the sections of
``paper_params.yaml``), then runs :class:`sma_nodes.campaign.driver.GraphCampaign`:
with ``start_nodes:=true`` (default) it starts the three nodes itself, with
``false`` it drives nodes already running on the same domain.
"""

import sys
from pathlib import Path

import rclpy
from rclpy.node import Node

from ..core.support.environment import limit_blas_threads
from ..core.support.errors import SmaError, report_user_error
from ..nodes.common import start_node
from ..nodes.parameters import ConfigParameters, declare_own

__all__ = ["CampaignParameters", "main"]


class CampaignParameters(Node):
    """Holds the campaign's parameters; the driver does the work."""

    def __init__(self, **kwargs):
        super().__init__("campaign", **kwargs)
        self.settings = ConfigParameters(
            self, ("structure", "sensors", "trial", "damage", "control", "identification")
        )
        own = {
            "out": ("out/campaign", "campaign directory: bags, trials, results.json, report"),
            "start_nodes": (
                True,
                "start plant_simulator, sma_controller and identifier as processes; false: attach to running ones",
            ),
            "wait_s": (30.0, "attached: how long to wait for a missing or lost node"),
            "rigs": (0, "rigs to start, the trials farmed out to them (0: one, /rig)"),
            "rig_ids": (
                "",
                "comma-separated rig ids (namespaces); attached: the rigs to drive "
                "(empty: every rig found)",
            ),
        }
        declare_own(self, own, read_only=True)


def main(args=None) -> int:
    from .driver import rig_ids
    from .run import guarded, run_and_report

    threads = limit_blas_threads()
    try:
        node = start_node(CampaignParameters, args, threads)
        config = node.settings.config
        out = Path(node.get_parameter("out").value)
        start_nodes = node.get_parameter("start_nodes").value
        wait_s = node.get_parameter("wait_s").value
        count, names = node.get_parameter("rigs").value, node.get_parameter("rig_ids").value
        node.destroy_node()
        rigs = rig_ids(count or None, names or None) if count or names else None
    except SmaError as exc:
        return report_user_error("campaign", exc)
    finally:
        rclpy.try_shutdown()
    # a ROS node exits 0 on Ctrl-C, as every other rig node does; sma-rig keeps the shell's 130
    return guarded(
        lambda: run_and_report(
            config, out, graph=True, start_nodes=start_nodes, wait_s=wait_s, rigs=rigs
        ),
        prog="campaign",
        interrupted=0,
    )


if __name__ == "__main__":
    sys.exit(main())
