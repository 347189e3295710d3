"""Packaging, install layout and ROS runtime checks.

These run against what ``make test`` builds: the venv (``sys.prefix``) and the
colcon workspace in ``ros2_ws/``. A missing build is a failure, not a skip.
"""

import ast
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
WS_INSTALL = REPO_ROOT / "ros2_ws" / "install"
PACKAGES = ("sma_nodes", "sma_msgs_py")
CORE_DIR = REPO_ROOT / "sma_nodes" / "sma_nodes" / "core"


# --- (a) colcon install layout ------------------------------------------------


def test_colcon_executable_dir_holds_sma_rig():
    lib_dir = WS_INSTALL / "sma_nodes" / "lib" / "sma_nodes"
    assert lib_dir.is_dir(), f"{lib_dir} is missing: run `make venv` (colcon build in ros2_ws/)"
    exe = lib_dir / "sma-rig"
    assert exe.is_file(), f"{exe} missing; found {sorted(os.listdir(lib_dir))}"
    assert os.access(exe, os.X_OK), f"{exe} is not executable"
    shebang = exe.read_text().splitlines()[0]
    assert shebang.startswith("#!"), shebang
    interpreter = Path(shebang[2:].split()[0])
    assert os.access(interpreter, os.X_OK), f"sma-rig points at a missing interpreter: {shebang}"


@pytest.mark.parametrize("pkg", PACKAGES)
def test_colcon_installed_ament_index_and_manifest(pkg):
    prefix = WS_INSTALL / pkg
    marker = prefix / "share" / "ament_index" / "resource_index" / "packages" / pkg
    assert marker.is_file(), f"ament index marker not installed: {marker}"
    assert (prefix / "share" / pkg / "package.xml").is_file()


@pytest.mark.parametrize("pkg", PACKAGES)
def test_ament_index_finds_package(pkg, monkeypatch):
    """What a sourced ``install/setup.bash`` gives ``ros2 run``: the package in the ament index."""
    from ament_index_python.packages import get_package_share_directory

    monkeypatch.setenv("AMENT_PREFIX_PATH", str(WS_INSTALL / pkg))
    share = Path(get_package_share_directory(pkg))
    assert (share / "package.xml").is_file()


def test_config_yaml_installed_to_share():
    src = sorted(p.name for p in (REPO_ROOT / "sma_nodes" / "sma_nodes" / "config").glob("*.yaml"))
    share = WS_INSTALL / "sma_nodes" / "share" / "sma_nodes" / "config"
    installed = sorted(p.name for p in share.glob("*.yaml"))
    missing = set(src) - set(installed)
    assert not missing, (
        f"config yaml not installed to {share}: {sorted(missing)} (re-run `make venv`)"
    )


def test_console_script_on_venv_path():
    assert sys.prefix != sys.base_prefix, "tests must run inside the project venv"
    script = Path(sys.prefix) / "bin" / "sma-rig"
    assert script.is_file() and os.access(script, os.X_OK), (
        f"{script} missing: `pip install -e sma_nodes` did not run"
    )


@pytest.mark.parametrize("pkg", PACKAGES)
def test_editable_import_from_repo_root_is_the_real_package(pkg):
    """With the repo root first on sys.path, ``./<pkg>/`` (the ROS package dir,
    no ``__init__.py``) must not shadow the Python package as a namespace."""
    result = subprocess.run(
        [sys.executable, "-c", f"import {pkg}; print({pkg}.__file__)"],
        capture_output=True,
        text=True,
        cwd=REPO_ROOT,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    expected = REPO_ROOT / pkg / pkg / "__init__.py"
    assert Path(result.stdout.strip()) == expected


# --- (b) package manifests ----------------------------------------------------


@pytest.mark.parametrize("pkg", PACKAGES)
def test_package_xml_is_format3_ament_python(pkg):
    path = REPO_ROOT / pkg / "package.xml"
    root = ET.parse(path).getroot()
    assert root.tag == "package"
    assert root.get("format") == "3"
    assert root.findtext("name") == pkg
    assert root.findtext("version") == "0.1.0"
    assert root.findtext("license") == "Apache-2.0"
    build_types = [e.text for e in root.findall("export/build_type")]
    assert build_types == ["ament_python"]
    exec_deps = {e.text for e in root.findall("exec_depend")}
    assert "rclpy" in exec_deps


@pytest.mark.parametrize("pkg", PACKAGES)
def test_package_xml_validates_with_catkin_pkg(pkg):
    # catkin_pkg is what colcon-ros itself uses to read manifests.
    from catkin_pkg.package import parse_package

    package = parse_package(str(REPO_ROOT / pkg / "package.xml"))
    package.validate()
    assert package.package_format == 3
    assert package.get_build_type() == "ament_python"


# --- (c) rclpy runtime --------------------------------------------------------


def test_rclpy_init_shutdown_in_fresh_context():
    import rclpy
    import rclpy.context

    context = rclpy.context.Context()
    rclpy.init(context=context)
    try:
        assert context.ok()
        assert context.get_domain_id() == int(os.environ["ROS_DOMAIN_ID"])
        node = rclpy.create_node("sma_packaging_probe", context=context)
        try:
            assert node.get_name() == "sma_packaging_probe"
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    assert not context.ok()


def test_session_domain_id_in_range():
    domain = int(os.environ["ROS_DOMAIN_ID"])
    assert 1 <= domain <= 101
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"


# --- (d) the numerical core stays free of ROS ----------------------------------


def _rclpy_imports(path):
    tree = ast.parse(path.read_text(), filename=str(path))
    hits = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        else:
            continue
        for name in names:
            if name == "rclpy" or name.startswith("rclpy."):
                hits.append(f"{path.relative_to(REPO_ROOT)}:{node.lineno}: {name}")
    return hits


def test_core_sources_do_not_import_rclpy():
    assert CORE_DIR.is_dir(), f"{CORE_DIR} is missing"
    hits = []
    for path in sorted(CORE_DIR.rglob("*.py")):
        hits.extend(_rclpy_imports(path))
    assert not hits, "sma_nodes.core must not import rclpy:\n" + "\n".join(hits)


def test_core_import_does_not_load_rclpy():
    """Importing every core module (transitively) must not pull in rclpy."""
    assert CORE_DIR.is_dir(), f"{CORE_DIR} is missing"
    code = (
        "import importlib, pkgutil, sys\n"
        "import sma_nodes.core as core\n"
        'for m in pkgutil.walk_packages(core.__path__, core.__name__ + "."):\n'
        "    importlib.import_module(m.name)\n"
        'bad = sorted(k for k in sys.modules if k == "rclpy" or k.startswith("rclpy."))\n'
        "assert not bad, bad\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        cwd=REPO_ROOT / "tests",
        timeout=300,
    )
    assert result.returncode == 0, result.stdout + result.stderr


# --- (e) typed public interfaces ------------------------------------------------

#: Where every public function is annotated (mypy.ini checks them).
TYPED = [
    *sorted(CORE_DIR.rglob("*.py")),
    *sorted((REPO_ROOT / "sma_nodes" / "sma_nodes" / "bag").glob("*.py")),
    *sorted((REPO_ROOT / "sma_msgs_py" / "sma_msgs_py").glob("*.py")),
]


def _unannotated(path):
    """``file:line name`` of every public function or method with an argument or return unannotated."""
    found = []

    def visit(node, private):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.ClassDef):
                visit(child, private or child.name.startswith("_"))
            elif isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                name = child.name
                if private or (name.startswith("_") and name != "__init__"):
                    continue
                args = child.args
                named = [a for a in args.posonlyargs + args.args + args.kwonlyargs]
                named = [a for a in named if a.arg not in ("self", "cls")]
                starred = [a for a in (args.vararg, args.kwarg) if a is not None]
                bare = [a.arg for a in named + starred if a.annotation is None]
                if bare or (child.returns is None and name != "__init__"):
                    found.append(f"{path.relative_to(REPO_ROOT)}:{child.lineno} {name} {bare}")

    visit(ast.parse(path.read_text()), False)
    return found


def test_public_functions_are_annotated_and_the_packages_say_so():
    missing = [line for path in TYPED for line in _unannotated(path)]
    assert not missing, "public functions without annotations:\n" + "\n".join(missing)
    for package in (
        REPO_ROOT / "sma_nodes" / "sma_nodes",
        REPO_ROOT / "sma_msgs_py" / "sma_msgs_py",
    ):
        assert (package / "py.typed").is_file(), f"{package} has no py.typed marker"
