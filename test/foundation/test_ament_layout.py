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

# The install fixture compiles the three C++ cores: beyond pytest.ini's 300 s on a loaded 2-core host.
pytestmark = pytest.mark.timeout(1200)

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


def compiled_cores() -> list[str]:
    """The extension modules of setup.py's CORES dict (keys like f"{PACKAGE}.estimation._estimator_core")."""
    tree = ast.parse((ROOT / "setup.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", None) == "CORES":
            names = []
            for key in node.value.keys:
                parts = key.values if isinstance(key, ast.JoinedStr) else [key]
                names.append("".join(p.value if isinstance(p, ast.Constant) else PACKAGE for p in parts))
            return names
    raise AssertionError("setup.py has no CORES dict")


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
    # The build compiles the three C++ cores (Pinocchio, OSQP and MuJoCo headers) one after the
    # other: minutes on the 2-core host, more under load (240 s timed out with the control core).
    result = subprocess.run([str(VENV_BIN / "colcon"), "build", "--base-paths", "src"], cwd=ws, env=env,
                            capture_output=True, text=True, timeout=900)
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


@pytest.mark.integration  # builds and runs the install
def test_installed_package_has_its_compiled_cores_and_runs_the_estimator_s(install):
    site = next((install / "lib").glob("python3*/site-packages"))
    for module in compiled_cores():
        folder, name = module.rsplit(".", 1)
        built = list((site / folder.replace(".", "/")).glob(f"{name}.*.so"))
        assert len(built) == 1, (module, built)
    code = ("import json; from kinova_safe_compliance.estimation import _estimator_core, ExternalTorqueEstimator;"
            "e = ExternalTorqueEstimator(); out = e.update([0.1] * 7, [0.0] * 7, [0.0] * 7, [[1.0] * 6]);"
            "print(json.dumps([_estimator_core.__file__, e._core.exact, out.tau_ext.tolist()]))")
    env = dict(os.environ, AMENT_PREFIX_PATH=str(install), PYTHONPATH=str(site))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         timeout=60, cwd=install)
    assert out.returncode == 0, out.stderr
    path, exact, tau_ext = json.loads(out.stdout.strip().splitlines()[-1])
    assert Path(path).is_relative_to(install), path  # the installed build, not the source tree's
    assert exact and len(tau_ext) == 7
