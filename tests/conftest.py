"""Session-wide test environment for the SMA rig.

Runs when pytest loads this file, i.e. before any test module is imported, so
that numeric libraries and rclpy see the settings below:

* a per-session ``ROS_DOMAIN_ID`` in 1..101 derived from the pid, so that two
  concurrent test sessions (or a running rig) on one host do not see each
  other's topics; override with ``SMA_TEST_ROS_DOMAIN_ID``;
* ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` so DDS discovery stays on this
  machine (``ROS_LOCALHOST_ONLY`` is removed: it is deprecated in Jazzy and
  conflicts with the new variable).

Nothing else: the product finds its own nodes and sets its own BLAS thread
limit (``OMP_NUM_THREADS`` and ``AMENT_PREFIX_PATH`` are not set here), so the
suite runs what a user's plain shell runs.
"""

import os
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent


def session_domain_id(pid=None):
    """Return the ROS domain id of this session: 1..101, never 0."""
    override = os.environ.get("SMA_TEST_ROS_DOMAIN_ID")
    if override:
        return int(override)
    pid = os.getpid() if pid is None else pid
    return 1 + pid % 101


def _configure_environment():
    os.environ["ROS_DOMAIN_ID"] = str(session_domain_id())
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.pop("ROS_LOCALHOST_ONLY", None)


_configure_environment()


def pytest_configure(config):
    # Again at configure time, in case a plugin touched the environment.
    _configure_environment()


def pytest_report_header(config):
    return (
        f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']} "
        f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']} "
        f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', '(unset: the rig limits BLAS itself)')}"
    )


@pytest.fixture(scope="session")
def repo_root():
    """Top directory of the repository."""
    return REPO_ROOT


@pytest.fixture
def rclpy_context():
    """An initialised, isolated rclpy context, shut down after the test."""
    import rclpy
    import rclpy.context

    context = rclpy.context.Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        if context.ok():
            rclpy.shutdown(context=context)


# --- fault-injection tally -------------------------------------------------------
FAULT_TALLY = {"bad inputs rejected": 0, "faults survived": 0, "recorded samples lost": 0}


@pytest.fixture
def fault_tally():
    """Counters the fault-injection tests add to; printed as one line at the end of the session."""
    return FAULT_TALLY


def pytest_terminal_summary(terminalreporter):
    if any(FAULT_TALLY.values()) or "fault" in str(terminalreporter.config.option.keyword):
        terminalreporter.write_line(
            "fault injection: {} bad inputs rejected, {} faults survived, {} recorded samples lost".format(
                FAULT_TALLY["bad inputs rejected"],
                FAULT_TALLY["faults survived"],
                FAULT_TALLY["recorded samples lost"],
            )
        )
