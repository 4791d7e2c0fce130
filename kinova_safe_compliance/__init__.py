"""kinova_safe_compliance: explicit safety and compliance on a torque-controlled Kinova Gen3.

Layers (docs/architecture.md): pure cores with no ROS import (``description``, ``dynamics`` and the
simulation, estimation, control and RDT packages), thin rclpy nodes in ``nodes``, and the
interface contract in ``msg_conventions/`` loaded by ``contract``.
"""

import os

__version__ = "0.1.0"

# The package never renders. Unless told otherwise, MuJoCo's import then skips its OpenGL probe,
# which starts a Python subprocess (glfw's library check) in the importing process's group: a
# Ctrl-C landing during that start-up printed a traceback into the launcher's output.
os.environ.setdefault("MUJOCO_GL", "disable")
