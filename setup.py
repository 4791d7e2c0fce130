"""ament_python build of kinova_safe_compliance (colcon build, pip install)."""

import importlib.util
import os
from glob import glob
from pathlib import Path

from pybind11.setup_helpers import ParallelCompile, Pybind11Extension, build_ext
from setuptools import find_packages, setup

PACKAGE = "kinova_safe_compliance"

# Executables, as `ros2 run kinova_safe_compliance <name>` and as console commands of a pip
# install. Only nodes and tools that exist and work are listed here.
CONSOLE_SCRIPTS = [
    "bringup = kinova_safe_compliance.tools.bringup:main",
    "bag_record = kinova_safe_compliance.tools.bag_record:main",
    "bag_replay = kinova_safe_compliance.tools.bag_replay:main",
    "live_view = kinova_safe_compliance.tools.live_view.cli:main",
    "gen3_driver = kinova_safe_compliance.nodes.gen3_driver:main",
    "qp_controller = kinova_safe_compliance.nodes.qp_controller:main",
    "torque_estimator = kinova_safe_compliance.nodes.torque_estimator:main",
    "wrench_publisher = kinova_safe_compliance.nodes.wrench_publisher:main",
]



def _package_dir(module: str) -> Path:
    """Where an installed Python package lives, found without importing it."""
    spec = importlib.util.find_spec(module)
    if spec is None or spec.origin is None:
        raise SystemExit(f"setup.py: {module} is not installed; run scripts/setup (requirements.txt)")
    return Path(spec.origin).parent


#: The compiled cores: extension module -> its folder under csrc/ (each also sees csrc/common/).
CORES = {
    f"{PACKAGE}.estimation._estimator_core": "csrc/estimation",
    f"{PACKAGE}.control._controller_core": "csrc/control",
    f"{PACKAGE}.sim._sim_core": "csrc/sim",
}


def _core_libraries(folder: str) -> tuple:
    """(shared libraries, their folders) one core alone links: the control core's DAQP, the
    daqp wheel's own module, which exports DAQP's C API (csrc/control/daqp_abi.hpp)."""
    if folder != "csrc/control":
        return [], []
    _package_dir("daqp")  # exits with the setup hint if the wheel is missing
    daqp = Path(importlib.util.find_spec("daqp").origin)  # the module file itself, daqp.cpython-*.so
    return [str(daqp)], [str(daqp.parent)]


def core_extension(name: str, folder: str) -> Pybind11Extension:
    """One per-step core in C++17, compiled against what the pinned wheels ship.

    Pinocchio's headers and libraries (``cmeel.prefix`` of ``pin``), Eigen (``cmeel-eigen``),
    OSQP's C API (the ``osqp`` wheel's own library and headers, so the solver is the one the
    Python binding runs) and MuJoCo's C API (the ``mujoco`` wheel's library and headers); the
    control core also DAQP's C API (the ``daqp`` wheel's module, no headers: _core_libraries).
    """
    prefix = _package_dir("pinocchio").parents[3]  # cmeel.prefix/lib/python3.X/site-packages/pinocchio
    osqp, mujoco = _package_dir("osqp"), _package_dir("mujoco")
    own_objects, own_dirs = _core_libraries(folder)
    return Pybind11Extension(
        name,
        sorted(glob(f"{folder}/*.cpp")),
        depends=sorted(glob(f"{folder}/*.hpp") + glob("csrc/common/*.hpp")),
        include_dirs=["csrc/common", folder, str(prefix / "include"), str(prefix / "include" / "eigen3"),
                      str(osqp / "codegen" / "codegen_src" / "inc" / "public"), str(mujoco / "include")],
        # Pinocchio's CMake target's interface definitions (lib/cmake/pinocchio).
        define_macros=[("BOOST_MPL_LIMIT_LIST_SIZE", "30"), ("BOOST_MPL_LIMIT_VECTOR_SIZE", "30"),
                       ("BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", None),
                       ("BOOST_FUSION_INVOKE_MAX_ARITY", "12"),
                       ("PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION", None), ("NDEBUG", None)],
        library_dirs=[str(prefix / "lib")],
        libraries=["pinocchio_default"],
        extra_objects=[str(next(osqp.glob("ext_builtin*.so"))), str(next(mujoco.glob("libmujoco.so*"))),
                       *own_objects],
        runtime_library_dirs=[str(prefix / "lib"), str(osqp), str(mujoco), *own_dirs],
        extra_compile_args=["-O2"],
        cxx_std=17,
    )


def core_extensions() -> list:
    """Every core, or only those named in KSC_CORES (comma-separated folders, for a developer's
    rebuild of one core: ``KSC_CORES=control python setup.py build_ext --inplace``)."""
    only = {x for x in os.environ.get("KSC_CORES", "").split(",") if x}
    return [core_extension(name, folder) for name, folder in CORES.items()
            if not only or Path(folder).name in only]


ParallelCompile("KSC_BUILD_JOBS", default=os.cpu_count() or 1).install()

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    package_data={f"{PACKAGE}.description": ["*.xml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", [path for path in glob("config/*") if os.path.isfile(path)]),
        (f"share/{PACKAGE}/config/foxglove", glob("config/foxglove/*.json")),
        (f"share/{PACKAGE}/config/deployments", glob("config/deployments/*.yaml")),
        (f"share/{PACKAGE}/msg_conventions", glob("msg_conventions/*")),
        (f"share/{PACKAGE}/description", glob(f"{PACKAGE}/description/*.xml")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="kinova_safe_compliance maintainers",
    maintainer_email="maintainers@kinova-safe-compliance.invalid",
    description="Explicit safety and compliance on a torque-controlled Kinova Gen3 (ROS 2 Jazzy).",
    license="BSD-3-Clause",
    tests_require=["pytest"],
    entry_points={"console_scripts": CONSOLE_SCRIPTS},
    ext_modules=core_extensions(),
    cmdclass={"build_ext": build_ext},
)
