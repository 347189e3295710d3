"""The bag package's dependencies: no rclpy until decode, only SmaError from the core."""

import ast
import subprocess
import sys
from pathlib import Path

BAG_DIR = Path(__file__).resolve().parents[2] / "sma_nodes" / "sma_nodes" / "bag"


def test_writing_reading_and_repairing_do_not_load_rclpy(tmp_path):
    code = (
        "import sys\n"
        "from sma_nodes.bag import BagWriter, TopicInfo, open_bag, repair_bag\n"
        f"d = {str(tmp_path / 'b')!r}\n"
        "w = BagWriter(d, topics=[TopicInfo('/clock', 'rosgraph_msgs/msg/Clock', {'depth': 1})])\n"
        "w.start_trial(0); w.write('/clock', bytes([0, 1, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0]), 5)\n"
        "w.end_trial(); w.close()\n"
        "bag = open_bag(d); assert [m.data for m in bag.messages()] == [bytes([0, 1, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0])]\n"
        "repair_bag(d)\n"
        "bad = sorted(k for k in sys.modules if k == 'rclpy' or k.startswith('rclpy.'))\n"
        "assert not bad, bad\n"
        "print(bag.decode(next(bag.messages())).clock.sec)\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, timeout=300
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert result.stdout.strip() == "1"


def test_only_smaerror_is_taken_from_the_core():
    imports = []
    for path in sorted(BAG_DIR.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if (
                isinstance(node, ast.ImportFrom)
                and node.module
                and node.module.startswith("sma_nodes")
            ):
                imports.append((node.module, tuple(a.name for a in node.names)))
            elif isinstance(node, ast.Import):
                imports += [(a.name, ()) for a in node.names if a.name.startswith("sma_nodes")]
    assert imports == [("sma_nodes.core.support.errors", ("SmaError",))]
