"""The paper's experiments in simulation, run from ``scripts/reproduce <experiment>``.

Each trial runs the whole node graph in lockstep as processes (``bringup``), on a timed scenario
of the simulated driver, recorded to a rosbag2 bag (``bag_record``); scoring reads the bag. No
module here imports rclpy: nodes and the recorder are subprocesses.

* :mod:`.cli` — the command line; :mod:`.settings` — ``config/experiments.yaml`` and ``--config``;
  :mod:`.registry` — which experiments exist.
* :mod:`.trial` — one trial's processes; :mod:`.processes` — ROS domain, ports, clean stops;
  :mod:`.context` — the loop over trials with a progress bar.
* :mod:`.signals` — a bag as aligned arrays, joint torques as end-effector wrenches;
  :mod:`.analysis` — pure metrics (RMSE, windows, statistics).
* :mod:`.report`, :mod:`.plots` — Markdown, ``results.json``, PNGs.
* :mod:`.motion` — QP velocity limits, tool speeds and displacements, pushes (the controller
  experiments).
* experiments: :mod:`.table1` (Table I / Fig. 3), :mod:`.fig2` (Fig. 2), :mod:`.table2` (Table II /
  Fig. 4), :mod:`.fig5` (Fig. 5), :mod:`.demo` (scripts/demo).
"""
