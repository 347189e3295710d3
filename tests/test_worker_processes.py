"""The rig's worker processes start clean beside a ROS node.

A plain fork copies a parent's ROS node but not its DDS threads: the child that
collects the copy crashes or hangs for good (a sweep in the suite hung so, after
an in-process node test). The workers come from a fork server instead
(``core.support.environment.worker_context``).
"""

import subprocess
import sys

HOLDER = """
import gc
import rclpy
from sma_nodes.core.experiment.offline_campaign import worker_pool


def main():
    rclpy.init()
    node = rclpy.create_node("holder")
    cycle = [node]
    cycle.append(cycle)  # garbage that only a collection frees
    del node, cycle
    gc.disable()  # still uncollected when the workers start
    with worker_pool(2) as pool:
        print("workers collected", sum(pool.map(gc.collect, [2, 2])))


if __name__ == "__main__":
    main()
"""


def test_campaign_workers_run_in_a_process_that_holds_a_ros_node(tmp_path):
    script = tmp_path / "holder.py"
    script.write_text(HOLDER)
    result = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr[-2000:]
    assert "workers collected" in result.stdout
