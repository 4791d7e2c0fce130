"""`colcon build` into a temporary workspace gives what `ros2 run` and the ament index expect."""

from __future__ import annotations

import ast
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = "kinova_safe_compliance"
VENV_BIN = Path(sys.executable).parent


def console_scripts() -> dict[str, str]:
    """name -> 'module:function' from setup.py's CONSOLE_SCRIPTS list."""
    tree = ast.parse((ROOT / "setup.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and node.targets[0].id == "CONSOLE_SCRIPTS":
            entries = ast.literal_eval(node.value)
            return dict(tuple(part.strip() for part in e.split("=")) for e in entries)
    raise AssertionError("setup.py has no CONSOLE_SCRIPTS list")


def tracked_files() -> list[str]:
    out = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT,
                         capture_output=True, text=True, check=True).stdout
    return [line for line in out.splitlines() if line and (ROOT / line).is_file()]


@pytest.fixture(scope="module")
def install(tmp_path_factory):
    ws = tmp_path_factory.mktemp("colcon_ws")
    src = ws / "src" / PACKAGE
    for rel in tracked_files():  # a clean copy: the build must not write into the source tree
        (src / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / rel, src / rel)
    env = dict(os.environ, PATH=f"{VENV_BIN}{os.pathsep}{os.environ['PATH']}")
    result = subprocess.run([str(VENV_BIN / "colcon"), "build", "--base-paths", "src"], cwd=ws, env=env,
                            capture_output=True, text=True, timeout=240)
    assert result.returncode == 0, result.stdout + result.stderr
    return ws / "install" / PACKAGE


def ament_query(prefix: Path, code: str):
    env = dict(os.environ, AMENT_PREFIX_PATH=str(prefix))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.integration  # builds and runs the install
def test_ament_index_finds_the_package_and_its_share(install):
    found = ament_query(install, (
        "import json; from ament_index_python.packages import get_package_prefix, get_package_share_directory;"
        f"print(json.dumps([get_package_prefix('{PACKAGE}'), get_package_share_directory('{PACKAGE}')]))"))
    prefix, share = map(Path, found)
    assert prefix == install
    for rel in ("package.xml", "config/README.md", "msg_conventions/interfaces.yaml",
                "msg_conventions/README.md", "description/gen3.xml"):
        assert (share / rel).is_file(), rel
    assert (install / "share/ament_index/resource_index/packages" / PACKAGE).is_file()


@pytest.mark.integration  # builds and runs the install
def test_every_entry_point_is_an_executable_in_lib(install):
    lib = install / "lib" / PACKAGE
    for name in console_scripts():
        exe = lib / name
        assert exe.is_file() and os.access(exe, os.X_OK), exe


@pytest.mark.integration  # builds and runs the install
def test_installed_package_reads_its_installed_files(install):
    site = next((install / "lib").glob("python3*/site-packages"))
    code = ("import json; from kinova_safe_compliance.resources import share_dir;"
            "from kinova_safe_compliance.contract import load_contract;"
            "from kinova_safe_compliance.description import MJCF_PATH;"
            "print(json.dumps([str(share_dir()), str(load_contract().path), str(MJCF_PATH)]))")
    env = dict(os.environ, AMENT_PREFIX_PATH=str(install), PYTHONPATH=str(site))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         timeout=60, cwd=install)
    assert out.returncode == 0, out.stderr
    share, contract, model = json.loads(out.stdout.strip().splitlines()[-1])
    assert Path(share) == install / "share" / PACKAGE
    assert Path(contract).is_relative_to(install) and Path(model).is_relative_to(install)


def test_editable_install_puts_console_commands_in_the_venv():
    for name in console_scripts():
        assert (VENV_BIN / name).is_file(), f"{name} missing from {VENV_BIN}: run scripts/setup"
