# kinova_safe_compliance interface contract: the single source of every public name.
#
# Nodes read their topic names, types and QoS, and their parameter declarations (type, default,
# range, read-only), from this file; tests check the nodes against it; README.md beside it is
# generated from it (scripts/contract_doc) and a test keeps the two equal.
#
# Conventions for all joint-indexed messages (sensor_msgs/msg/JointState):
#   name = [joint_1 .. joint_7] in this order; arrays have 7 entries (or 0 where a field is unused).
#   Joint angles follow the URDF/MJCF: rotation about +z of the child link, q = 0 is the candle pose.
#   Torques are positive along +z of the joint (the torque the parent applies to the child link).
#   Continuous joints (1, 3, 5, 7) are wrapped to (-pi, pi] in every published position.
# Wrenches are the wrench the ENVIRONMENT applies ON the robot, expressed in header.frame_id, with
# the moment taken about that frame's origin (so tau_sensor = J_l^T F_l, eq. (2) of the paper).
# Stamps: simulation time in lockstep (the driver publishes /clock), wall time in realtime.
# Topics with no subscriber in the graph (subscribers: [], analysis and /sim/ ground truth) are
# published only while something subscribes, then at their full rate; the 1 kHz topics travel
# as CDR bytes written and read by kinova_safe_compliance.nodes.common (the same wire format).

version: 1

joints: [joint_1, joint_2, joint_3, joint_4, joint_5, joint_6, joint_7]

frames:
  base_link: robot base; the world frame of every pose and "world"-axes Jacobian
  flange: end_effector_link of Kinova's description, the tool flange (interface module face)
  ft_frame: F/T sensor measuring frame, centre of the sensor's tool-side face, axes parallel to flange
  tool: tool frame, 50 mm beyond ft_frame along its z axis; the pose task's default frame

qos_profiles:
  # 1 kHz streams: newest sample wins, never block the publisher (ROS's sensor-data profile).
  sensor_data: {reliability: best_effort, durability: volatile, history: keep_last, depth: 5}
  # Low-rate status and inputs that must not be lost.
  reliable: {reliability: reliable, durability: volatile, history: keep_last, depth: 10}
  # /clock, as ROS defines it.
  clock: {reliability: best_effort, durability: volatile, history: keep_last, depth: 1}

topics:
  /gen3/joint_states:
    type: sensor_msgs/msg/JointState
    publisher: gen3_driver
    subscribers: [torque_estimator, qp_controller]
    rate_hz: 1000
    qos: sensor_data
    frame_id: ""
    fields:
      name: "[joint_1 .. joint_7]"
      position: "[rad] measured joint angle, continuous joints wrapped to (-pi, pi]"
      velocity: "[rad/s] measured joint velocity"
      effort: "[N.m] measured joint torque at the actuator output (torque sensor), sign as above"
  /gen3/joint_command:
    type: sensor_msgs/msg/JointState
    publisher: qp_controller
    subscribers: [gen3_driver]
    rate_hz: 1000
    qos: sensor_data
    frame_id: ""
    fields:
      name: "[joint_1 .. joint_7], required, in this order"
      position: "[rad] Kortex-style echoed position: must track the measured position (a following error above 5 deg faults)"
      velocity: "unused (empty)"
      effort: "[N.m] commanded motor-side joint torque tau^r (eq. (10)); clipped to the actuator limits"
  /gen3/status:
    type: diagnostic_msgs/msg/DiagnosticStatus
    publisher: gen3_driver
    subscribers: [qp_controller]
    rate_hz: 50
    qos: reliable
    frame_id: ""
    fields:
      level: "OK in servoing without fault, WARN when not in torque mode, ERROR in fault; also published at once when the servoing mode changes (the controller commands only in LOW_LEVEL)"
      message: "Kortex arm state (SERVOING_READY, SERVOING_LOW_LEVEL, IN_FAULT)"
      values: "key/value pairs: servoing_mode, control_modes, fault_bank_a per joint, counters"
  /ft_sensor/wrench:
    type: geometry_msgs/msg/WrenchStamped
    publisher: wrench_publisher
    subscribers: [torque_estimator]
    rate_hz: 1000
    qos: sensor_data
    frame_id: ft_frame
    fields:
      header.stamp: "one message per new RDT record, the newest of each drain (a record whose status is an ERROR, saturation or a hardware fault, is not published, nor is anything non-finite: diagnostics say why); stamp_mode receive_time (default): node clock when the record was read; stamp_mode sequence: ft_sequence * sequence_period_s (1/7000 s), which with the simulated box (ft_sequence += 7 per 1 ms step) equals the simulation time of the step, so joint states and wrenches pair by stamp"
      wrench.force: "[N] force applied on the robot beyond the sensor, ft_frame axes; the tool's static weight subtracted when tool_mass_kg > 0"
      wrench.torque: "[N.m] moment about the ft_frame origin, ft_frame axes"
  /ft_sensor/gravity:
    type: geometry_msgs/msg/Vector3Stamped
    publisher: gen3_driver
    subscribers: [wrench_publisher]
    rate_hz: 1000
    qos: sensor_data
    frame_id: ft_frame
    fields:
      header.stamp: "the stamp of the /gen3/joint_states message it was computed from; published after it, only while subscribed (the wrench publisher subscribes while tool_mass_kg > 0)"
      vector: "[m/s^2] gravity in ft_frame axes, R^T g (R: orientation of ft_frame in base_link at the published joint angles, Pinocchio model; g = (0, 0, -9.81) in base_link); with a real box, any node that knows the sensor's orientation (TF, an IMU on the tool) publishes it, so the wrench publisher needs no robot model"
  /torque_estimator/external_torque:
    type: sensor_msgs/msg/JointState
    publisher: torque_estimator
    subscribers: [qp_controller]
    rate_hz: 1000
    qos: sensor_data
    frame_id: ""
    fields:
      name: "[joint_1 .. joint_7]"
      effort: "[N.m] estimated external joint torque tau_hat_e = r + tau_filtered (eq. (7))"
  /torque_estimator/residual:
    type: sensor_msgs/msg/JointState
    publisher: torque_estimator
    subscribers: []
    rate_hz: 1000
    qos: sensor_data
    frame_id: ""
    fields:
      name: "[joint_1 .. joint_7]"
      effort: "[N.m] momentum residual r alone (eq. (3))"
  /torque_estimator/ft_filtered:
    type: sensor_msgs/msg/JointState
    publisher: torque_estimator
    subscribers: []
    rate_hz: 1000
    qos: sensor_data
    frame_id: ""
    fields:
      name: "[joint_1 .. joint_7]"
      effort: "[N.m] high-passed F/T joint torque tau_filtered = s/(K_I+s) J_l^T F_l (eq. (6))"
  /torque_estimator/ee_wrench:
    type: geometry_msgs/msg/WrenchStamped
    publisher: torque_estimator
    subscribers: []
    rate_hz: 1000
    qos: sensor_data
    frame_id: ft_frame
    fields:
      wrench: "[N, N.m] equivalent wrench (J^T)^+ tau_hat_e at ft_frame, to compare with /ft_sensor/wrench"
  /qp_controller/target_pose:
    type: geometry_msgs/msg/PoseStamped
    publisher: user
    subscribers: [qp_controller]
    rate_hz: 0
    qos: reliable
    frame_id: base_link
    fields:
      pose: "[m, unit quaternion] target pose x^o of the pose task's frame (tasks.ee_pose.frame, default tool) in base_link; another header.frame_id, a non-finite value or a quaternion norm off 1 by more than 1e-3 is rejected"
  /qp_controller/reflex:
    type: diagnostic_msgs/msg/DiagnosticStatus
    publisher: qp_controller
    subscribers: []
    rate_hz: 0
    qos: reliable
    frame_id: ""
    fields:
      level: "ERROR when a collision reflex latched (one message), OK when ~/clear_reflex cleared it (one message)"
      message: "what crossed (the joint's |tau_hat_e| [N.m] or the contact force [N]), its threshold and the reaction"
      values: "latched, cause (joint_torque or contact_force), joint, value, threshold, unit, reaction, stamp_s, count"
  /qp_controller/status:
    type: diagnostic_msgs/msg/DiagnosticStatus
    publisher: qp_controller
    subscribers: []
    rate_hz: 50
    qos: reliable
    frame_id: ""
    fields:
      level: "OK when the QP solved, WARN on stale inputs, ERROR on the fallback torque"
      values: "qp_time_us, iterations, active_constraints, gamma values, fallback count"
  /diagnostics:
    type: diagnostic_msgs/msg/DiagnosticArray
    publisher: every node
    subscribers: []
    rate_hz: 1
    qos: reliable
    frame_id: ""
    fields:
      status: "one DiagnosticStatus per node, named \"<node>: <part>\" with the hardware it concerns (nodes.<node>.diagnostics); values are plain key/value pairs: rates, counters (integers), flags (true/false), names"
  /clock:
    type: rosgraph_msgs/msg/Clock
    publisher: gen3_driver
    subscribers: [every node with use_sim_time]
    rate_hz: 1000
    qos: clock
    frame_id: ""
    fields:
      clock: "[s] simulation time, published in lockstep mode only"
  /bag_record/progress:
    type: rosgraph_msgs/msg/Clock
    publisher: bag_record
    subscribers: [gen3_driver]
    rate_hz: 100
    qos: reliable
    frame_id: ""
    fields:
      clock: "[s] stamp of the newest /gen3/joint_states the recorder has written: sent once the stamps have advanced 10 ms, and whenever the recorder has caught up (1 ms with nothing new); the lockstep driver paces the graph on it (lockstep_recorder_lag_s)"
  /sim/external_torque:
    type: sensor_msgs/msg/JointState
    publisher: gen3_driver
    subscribers: []
    rate_hz: 1000
    qos: sensor_data
    frame_id: ""
    fields:
      name: "[joint_1 .. joint_7]"
      effort: "[N.m] simulation ground truth: true external joint torque tau^e (friction excluded)"
  /sim/ft_wrench:
    type: geometry_msgs/msg/WrenchStamped
    publisher: gen3_driver
    subscribers: []
    rate_hz: 1000
    qos: sensor_data
    frame_id: ft_frame
    fields:
      wrench: "[N, N.m] simulation ground truth: true wrench at the F/T sensor, conventions as /ft_sensor/wrench"
  /sim/payload:
    type: std_msgs/msg/Float64
    publisher: user
    subscribers: [gen3_driver]
    rate_hz: 0
    qos: reliable
    frame_id: ""
    fields:
      data: "[kg] attach a payload of this mass at the tool; 0 detaches the current one (it falls)"
  /sim/drop_weight:
    type: std_msgs/msg/Float64MultiArray
    publisher: user
    subscribers: [gen3_driver]
    rate_hz: 0
    qos: reliable
    frame_id: ""
    fields:
      data: "[mass kg, height m]: release a free weight this high above the tool (an impact)"
  /sim/apply_wrench:
    type: geometry_msgs/msg/WrenchStamped
    publisher: user
    subscribers: [gen3_driver]
    rate_hz: 0
    qos: reliable
    frame_id: "name of the body it acts on"
    fields:
      header.frame_id: "body name (a link of the arm, ft_frame or tool)"
      header.stamp: "duration of the wrench [s] (sec + nanosec; standard messages have no duration field); zero = until replaced"
      wrench: "[N, N.m] world axes, at the body's frame origin; a zero wrench clears"

services:
  /gen3_driver/start_torque_mode:
    type: std_srvs/srv/Trigger
    server: gen3_driver
    meaning: "Kortex sequence: low-level servoing now (the controller starts streaming), every actuator to TORQUE at the first command; fails with the Kortex error name if a precondition is not met (the switch's own result is logged)"
  /gen3_driver/stop_torque_mode:
    type: std_srvs/srv/Trigger
    server: gen3_driver
    meaning: "every actuator back to POSITION (holding the current position), then single-level servoing"
  /gen3_driver/clear_faults:
    type: std_srvs/srv/Trigger
    server: gen3_driver
    meaning: "clear latched faults (arm back to SERVOING_READY, position hold)"
  /gen3_driver/calibrate_torque_offsets:
    type: std_srvs/srv/Trigger
    server: gen3_driver
    meaning: "Kinova's candle-pose torque-offset procedure (Set Offset on every actuator), before torque mode: the readings lose their bias; refused in low-level servoing"
  /qp_controller/reset_targets:
    type: std_srvs/srv/Trigger
    server: qp_controller
    meaning: "both tasks' targets taken from the current state at the next tick (a restart after a stamp gap keeps them)"
  /qp_controller/clear_reflex:
    type: std_srvs/srv/Trigger
    server: qp_controller
    meaning: "unlatch the collision reflex: the gammas ramp back to their parameters and both targets are taken from the state at the next tick; success false (nothing to clear) if none was latched"
  /wrench_publisher/bias:
    type: std_srvs/srv/Trigger
    server: wrench_publisher
    meaning: "software bias (RDT 0x0042): the current wrench becomes zero; streaming restarts"
  /torque_estimator/zero:
    type: std_srvs/srv/Trigger
    server: torque_estimator
    meaning: "while nothing touches the arm: the mean tau_hat_e of the last zero.window_s becomes an offset taken from tau_hat_e, r and ee_wrench (not ft_filtered) from the next sample on; refused (success false, the reason and the speed in message) while any |qdot_i| in the window exceeds zero.max_speed or before 5/K_I + zero.window_s since the estimator's (re)start; a new zero replaces the offset"

# Parameters: type, default, unit, range [min, max] (inclusive) or choices, read_only, description.
# Structure is read-only; gains and weights are dynamic. Values live in config/<node>.yaml.
nodes:
  gen3_driver:
    executable: gen3_driver
    diagnostics: {name: "gen3_driver: arm", hardware_id: kinova_gen3_sim}
    parameters:
      clock_mode: {type: string, default: realtime, choices: [realtime, lockstep], read_only: true,
                   description: "realtime: step every 1 ms of wall time; lockstep: step when the answering command arrived, publish /clock"}
      spin_mode: {type: string, default: waitset, choices: [waitset, executor], read_only: true,
                  description: "waitset: the 1 kHz subscriptions on one persistent wait set, the rest on the executor every 20 ms (kinova_safe_compliance.nodes.common.spin); executor: rclpy's SingleThreadedExecutor for everything"}
      realtime_priority: {type: integer, default: 50, range: [0, 98], read_only: true,
                          description: "SCHED_FIFO priority of every thread of the process (1-98; 0: normal scheduling); without CAP_SYS_NICE the node logs that it was refused and runs normally"}
      timing_log_file: {type: string, default: "", read_only: true,
                        description: "write per-step timing arrays (.npz) to this file at shutdown, for scripts/bench; empty: off"}
      lockstep_timeout_s: {type: double, default: 0.5, unit: s, range: [0.001, 60.0], read_only: false,
                   description: "lockstep: wall time to wait for the command answering the current state before stepping without one (counted as missed)"}
      lockstep_min_subscribers: {type: integer, default: 1, unit: "", range: [0, 100], read_only: true,
                   description: "lockstep start gate: state 0 is published once /gen3/joint_states has this many subscribers (or after 10 s)"}
      lockstep_wait_for_ft_client: {type: bool, default: true, read_only: true,
                   description: "lockstep start gate: also wait until an RDT client streams from the simulated box"}
      lockstep_start_settle_s: {type: double, default: 0.5, unit: s, range: [0.0, 10.0], read_only: true,
                   description: "lockstep start gate: publish state 0 only once the gate has held this long; the counts are the writers' side of each match, and a subscriber whose own side comes later loses what was sent before (a recorder lost states 0-8)"}
      lockstep_start_timeout_s: {type: double, default: 60.0, unit: s, range: [1.0, 3600.0], read_only: true,
                   description: "lockstep: wall time state 0 may wait for its first command (republished every 0.1 s meanwhile); then the driver says why and exits with code 2 instead of waiting for ever"}
      lockstep_recorder_lag_s: {type: double, default: 0.0, unit: s, range: [0.0, 10.0], read_only: true,
                   description: "lockstep: hold the answered state's step while a recorder reporting on /bag_record/progress is more than this much simulation time behind it, so that a recorder outpaced by the graph loses no best-effort sample; a recorder that leaves the graph no longer holds it; 0 = never wait"}
      status_rate_hz: {type: double, default: 50.0, unit: Hz, range: [1.0, 1000.0], read_only: true,
                   description: "rate of /gen3/status"}
      scenario_file: {type: string, default: "", read_only: true,
                   description: "YAML list of timed simulation actions applied at exact simulation times (kinova_safe_compliance.sim.schedule); empty = none"}
      publish_ground_truth: {type: bool, default: true, read_only: true,
                   description: "publish /sim/external_torque and /sim/ft_wrench every step (while subscribed)"}
      ft_box.enabled: {type: bool, default: true, read_only: true,
                   description: "host the simulated ATI Net F/T box (RDT over UDP) fed with the simulated wrench"}
      ft_box.address: {type: string, default: 127.0.0.1, read_only: true,
                   description: "IP address the simulated box binds"}
      ft_box.network_namespace: {type: string, default: "", read_only: true,
                   description: "Linux network namespace (ip netns) the simulated box answers in, as a box on a host of its own; empty = the driver's"}
      ft_box.port: {type: integer, default: 49152, unit: "", range: [0, 65535], read_only: true,
                   description: "UDP port of the simulated box (ATI's RDT port; 0 = any free port)"}
      ft_box.counts_per_force: {type: double, default: 1000000.0, unit: counts/N, range: [1.0, 1000000000.0], read_only: true,
                   description: "cfgcpf of the simulated box"}
      ft_box.counts_per_torque: {type: double, default: 1000000.0, unit: counts/(N.m), range: [1.0, 1000000000.0], read_only: true,
                   description: "cfgcpt of the simulated box"}
      ft_box.allow_takeover: {type: bool, default: true, read_only: true,
                   description: "a start from another RDT client while the box streams takes the stream, as on a real Net F/T (the newest requester wins, the old client sees silence); false: the box keeps its client and ignores, and counts, the others' starts"}
      # Simulation and reality gap (kinova_safe_compliance.sim.config; a test keeps the two equal).
      # All read-only: the model is built once at start-up.
      reality_gap: {type: bool, default: true, read_only: true,
        description: "master switch: false turns every effect off"}
      seed: {type: integer, default: 0, range: [0, 9223372036854775807], read_only: true,
        description: "seed of every random draw (model error, bias, noise)"}
      initial_position: {type: double_array, default: [0.0, 0.26179939, 3.14159265, -2.26892803, 0.0, 0.95993109, 1.57079633], unit: "rad", size: [7], read_only: true,
        description: "initial joint angles (gen3.xml home)"}
      friction.coulomb_large: {type: double, default: 1.5, unit: "N.m", range: [0.0, 20.0], read_only: true,
        description: "Coulomb level, large actuators (estimate)"}
      friction.coulomb_small: {type: double, default: 0.6, unit: "N.m", range: [0.0, 10.0], read_only: true,
        description: "Coulomb level, small actuators (estimate)"}
      friction.viscous_large: {type: double, default: 0.5, unit: "N.m.s/rad", range: [0.0, 20.0], read_only: true,
        description: "viscous coefficient, large (estimate)"}
      friction.viscous_small: {type: double, default: 0.25, unit: "N.m.s/rad", range: [0.0, 10.0], read_only: true,
        description: "viscous coefficient, small (estimate)"}
      friction.smoothing_velocity: {type: double, default: 0.1, unit: "rad/s", range: [0.001, 10.0], read_only: true,
        description: "v_s of tanh(q\u0307/v_s): width of the Coulomb sign change"}
      armature.large: {type: double, default: 0.0193, unit: "kg.m^2", range: [0.0001, 1.0], read_only: true,
        description: "armature, joints 1-4 (MJCF)"}
      armature.small: {type: double, default: 0.015, unit: "kg.m^2", range: [0.0001, 1.0], read_only: true,
        description: "armature, joints 5-7 (MJCF)"}
      torque_sensor.noise_std_large: {type: double, default: 0.1, unit: "N.m", range: [0.0, 10.0], read_only: true,
        description: "white-noise std, large actuators"}
      torque_sensor.noise_std_small: {type: double, default: 0.05, unit: "N.m", range: [0.0, 5.0], read_only: true,
        description: "white-noise std, small actuators"}
      torque_sensor.bias_std_large: {type: double, default: 0.5, unit: "N.m", range: [0.0, 20.0], read_only: true,
        description: "std of the per-joint bias draw, large"}
      torque_sensor.bias_std_small: {type: double, default: 0.2, unit: "N.m", range: [0.0, 10.0], read_only: true,
        description: "std of the per-joint bias draw, small"}
      torque_sensor.bias: {type: double_array, default: [], unit: "N.m", range: [-20.0, 20.0], size: [0, 7], read_only: true,
        description: "explicit per-joint bias; empty = drawn from seed"}
      torque_sensor.feedback_sign: {type: integer, default: 1, unit: "1", range: [-1, 1], read_only: true,
        description: "+1 = URDF joint-torque sign (kortex md \u00a75), or -1"}
      encoder.resolution: {type: double, default: 9.587379924285257e-05, unit: "rad", range: [0.0, 0.01], read_only: true,
        description: "quantisation step; 0 = off"}
      model_error.mass_scale: {type: double, default: 0.05, unit: "1", range: [0.0, 0.5], read_only: true,
        description: "relative half-range s of the mass factors"}
      model_error.com_offset: {type: double, default: 0.005, unit: "m", range: [0.0, 0.05], read_only: true,
        description: "half-range c of the COM shift per axis"}
      ft_sensor.force_noise_std: {type: double, default: 0.1, unit: "N", range: [0.0, 50.0], read_only: true,
        description: "force noise std per axis"}
      ft_sensor.torque_noise_std: {type: double, default: 0.002, unit: "N.m", range: [0.0, 5.0], read_only: true,
        description: "torque noise std per axis"}
      ft_sensor.force_bias: {type: double_array, default: [0.4, -0.3, 1.2], unit: "N", range: [-500.0, 500.0], size: [3], read_only: true,
        description: "untared force offset"}
      ft_sensor.torque_bias: {type: double_array, default: [0.01, -0.008, 0.004], unit: "N.m", range: [-50.0, 50.0], size: [3], read_only: true,
        description: "untared torque offset"}
      position_loop.bandwidth_hz: {type: double, default: 20.0, unit: "Hz", range: [0.5, 60.0], read_only: true,
        description: "closed-loop natural frequency (estimate)"}
      position_loop.damping_ratio: {type: double, default: 1.0, unit: "1", range: [0.1, 2.0], read_only: true,
        description: "closed-loop damping ratio"}
      kortex.following_error_deg: {type: double, default: 5.0, unit: "deg", range: [0.1, 10.0], read_only: true,
        description: "FOLLOWING_ERROR threshold (UG85)"}
      kortex.max_velocity_large_deg_s: {type: double, default: 120.0, unit: "deg/s", range: [1.0, 150.0], read_only: true,
        description: "MAXIMUM_VELOCITY, large"}
      kortex.max_velocity_small_deg_s: {type: double, default: 200.0, unit: "deg/s", range: [1.0, 250.0], read_only: true,
        description: "MAXIMUM_VELOCITY, small"}
      kortex.max_torque_large: {type: double, default: 104.5, unit: "N.m", range: [1.0, 105.0], read_only: true,
        description: "MAXIMUM_TORQUE reading, large (UG85)"}
      kortex.max_torque_small: {type: double, default: 51.3, unit: "N.m", range: [1.0, 52.0], read_only: true,
        description: "MAXIMUM_TORQUE reading, small (UG85)"}
      kortex.watchdog_timeout: {type: double, default: 0.02, unit: "s", range: [0.002, 60.0], read_only: true,
        description: "silent stream in TORQUE -> WATCHDOG_TRIGGERED: 20 missed 1 kHz periods (Kortex gives no actuator period; libfranka's 20 lost packets in a row)"}
      kortex.switch_tolerance_deg: {type: double, default: 0.5, unit: "deg", range: [0.001, 5.0], read_only: true,
        description: "|commanded - measured| allowed when switching control mode (estimate, < 3 deg warning)"}
      scene.payload_mass: {type: double, default: 1.25, unit: "kg", range: [0.01, 10.0], read_only: true,
        description: "default payload mass (paper, Table I)"}
      scene.payload_radius: {type: double, default: 0.03, unit: "m", range: [0.005, 0.045], read_only: true,
        description: "payload sphere radius (1.25 kg of lead); < 50 mm, so it never reaches the F/T sensor body"}
      scene.weight_mass: {type: double, default: 0.5, unit: "kg", range: [0.01, 10.0], read_only: true,
        description: "default mass of the dropped weight"}
      scene.weight_radius: {type: double, default: 0.025, unit: "m", range: [0.005, 0.1], read_only: true,
        description: "dropped weight sphere radius"}
  wrench_publisher:
    executable: wrench_publisher
    diagnostics: {name: "wrench_publisher: ft_sensor"}  # hardware_id: the box's sensor_address:sensor_port
    parameters:
      sensor_address: {type: string, default: 127.0.0.1, read_only: true,
                       description: "IPv4 address (or host name) of the Net F/T or Axia box"}
      sensor_port: {type: integer, default: 49152, range: [1, 65535], read_only: true,
                    description: "UDP port of the box's RDT server"}
      device: {type: string, default: net_ft, choices: [net_ft, axia], read_only: true,
               description: "status-word bit map of the box (they differ, ati_rdt_protocol.md section 5)"}
      counts_per_force: {type: double, default: 1000000.0, unit: counts/N, range: [1.0e-6, 1.0e+12], read_only: true,
                         description: "cfgcpf of the box's active calibration (netftapi2.xml); F = counts / counts_per_force"}
      counts_per_torque: {type: double, default: 1000000.0, unit: counts/(N.m), range: [1.0e-6, 1.0e+12], read_only: true,
                          description: "cfgcpt of the box's active calibration; T = counts / counts_per_torque"}
      frame_id: {type: string, default: ft_frame, read_only: true,
                 description: "header.frame_id of /ft_sensor/wrench: the sensor's measuring frame"}
      poll_period_s: {type: double, default: 0.0, unit: s, range: [0.0, 0.1], read_only: true,
                      description: "0: drain the socket as each datagram arrives and publish every record; > 0: drain at most once per period and publish the newest record (a box streaming faster than needed)"}
      realtime_priority: {type: integer, default: 42, range: [0, 98], read_only: true,
                          description: "SCHED_FIFO priority of every thread of the process (1-98; 0: normal scheduling); without CAP_SYS_NICE the node logs that it was refused and runs normally"}
      min_subscribers: {type: integer, default: 0, unit: "", range: [0, 100], read_only: true,
                        description: "send the first start request only once this many subscribers are matched on /ft_sensor/wrench (lockstep: the estimator and a recorder, so no wrench is published before they listen); 0 = start at once"}
      silence_timeout_s: {type: double, default: 0.1, unit: s, range: [0.005, 10.0], read_only: false,
                          description: "no valid record for this long (wall time): diagnostics ERROR and the start request re-sent every period; with tool compensation, a /ft_sensor/gravity message older than this withholds the wrench; must exceed 2 * poll_period_s"}
      stamp_mode: {type: string, default: receive_time, choices: [receive_time, sequence], read_only: true,
                   description: "header.stamp: receive_time = node clock when the record is read (a real box); sequence = ft_sequence * sequence_period_s (the simulated box in lockstep: the step's simulation time)"}
      sequence_period_s: {type: double, default: 0.00014285714285714287, unit: s, range: [1.0e-6, 1.0], read_only: true,
                          description: "time per ft_sequence count in stamp_mode sequence: 1/7000 s, the Net F/T internal rate (the simulated box adds 7 per 1 ms step)"}
      tool_mass_kg: {type: double, default: 0.0, unit: kg, range: [0.0, 20.0], read_only: false,
                     description: "mass of a tool beyond the sensor whose static weight is subtracted (gravity in ft_frame from /ft_sensor/gravity); 0 = no compensation; bias the box without the tool"}
      tool_com_m: {type: double_array, default: [0.0, 0.0, 0.0], unit: m, size: [3], read_only: false,
                   description: "centre of mass of that tool, x y z in ft_frame, each within 1 m"}
  torque_estimator:
    executable: torque_estimator
    diagnostics: {name: "torque_estimator: estimation", hardware_id: kinova_gen3_sim}
    parameters:
      residual_gain: {type: double, default: 10.0, unit: 1/s, range: [0.01, 500.0], read_only: false,
                      description: "K_I of the momentum residual (eq. (3)); K_I * dt < 1"}
      spin_mode: {type: string, default: waitset, choices: [waitset, executor], read_only: true,
                  description: "waitset: the 1 kHz subscriptions on one persistent wait set, the rest on the executor every 20 ms (kinova_safe_compliance.nodes.common.spin); executor: rclpy's SingleThreadedExecutor for everything"}
      realtime_priority: {type: integer, default: 40, range: [0, 98], read_only: true,
                          description: "SCHED_FIFO priority of every thread of the process (1-98; 0: normal scheduling); without CAP_SYS_NICE the node logs that it was refused and runs normally"}
      use_ft_sensor: {type: bool, default: true, read_only: false,
                      description: "fuse the F/T sensor (eqs. (6)-(7)); false: tau_hat_e = r alone; switching is bumpless"}
      wrench_timeout_s: {type: double, default: 0.02, unit: s, range: [0.001, 10.0], read_only: false,
                         description: "a joint state stamped more than this after the newest wrench is estimated from the residual alone (flagged stale); fused again, bumplessly, when wrenches return"}
      joint_state_timeout_s: {type: double, default: 0.1, unit: s, range: [0.001, 10.0], read_only: false,
                              description: "no joint state for this long (wall time) is flagged stale; a stamp gap larger than this restarts the residual (r = 0)"}
      sync_timeout_s: {type: double, default: 0.0, unit: s, range: [0.0, 10.0], read_only: false,
                       description: "lockstep: hold a joint state stamped t until the wrench stamped t (within 1 us) arrives or this much wall time passes, then use the newest wrench; 0: never wait, use the newest wrench (realtime)"}
      dt: {type: double, default: 0.001, unit: s, range: [0.0001, 0.1], read_only: true,
           description: "sampling period of the residual and the fusion filter (the joint-state period)"}
      zero.max_speed: {type: double, default: 0.01, unit: rad/s, range: [0.0001, 1.0], read_only: false,
                       description: "~/zero is refused if any |qdot_i| over the last zero.window_s exceeded this (about 6x the encoders' noise at rest in the simulation, 0.0016 rad/s)"}
      zero.window_s: {type: double, default: 0.5, unit: s, range: [0.1, 10.0], read_only: true,
                      description: "~/zero averages the raw tau_hat_e of this last window into the offset and checks stillness over it; it also needs 5/K_I of settling before it (at least one sample at the largest dt)"}
      zero.at_stamp_s: {type: double, default: -1.0, unit: s, range: [-1.0, 1.0e+10], read_only: true,
                        description: "zero once, as ~/zero does, just before the first joint state stamped at or after this time (lockstep: simulation time; the experiments' deterministic zero); < 0: never"}
  qp_controller:
    executable: qp_controller
    diagnostics: {name: "qp_controller: control", hardware_id: kinova_gen3_sim}
    parameters:
      tasks.ee_pose.gamma: {type: double, default: 0.0, unit: "1", range: [0.0, 1.0], read_only: false,
                            description: "compliance gamma_k of the end-effector pose task (eq. (24)); 0 stiff, 1 compliant"}
      spin_mode: {type: string, default: waitset, choices: [waitset, executor], read_only: true,
                  description: "waitset: the 1 kHz subscriptions on one persistent wait set, the rest on the executor every 20 ms (kinova_safe_compliance.nodes.common.spin); executor: rclpy's SingleThreadedExecutor for everything"}
      realtime_priority: {type: integer, default: 45, range: [0, 98], read_only: true,
                          description: "SCHED_FIFO priority of every thread of the process (1-98; 0: normal scheduling); without CAP_SYS_NICE the node logs that it was refused and runs normally"}
      timing_log_file: {type: string, default: "", read_only: true,
                        description: "write per-step timing arrays (.npz) to this file at shutdown, for scripts/bench; empty: off"}
      tasks.posture.gamma: {type: double, default: 1.0, unit: "1", range: [0.0, 1.0], read_only: false,
                            description: "compliance gamma_0 of the posture (null-space) task (eq. (24)); 0 stiff, 1 compliant"}
      gamma_ramp_time_s: {type: double, default: 0.2, unit: s, range: [0.0, 10.0], read_only: false,
                          description: "a gamma change moves linearly to the new value over this time (0: in one tick), so a switch causes no torque jump"}
      # End-effector pose task (eq. (19)): per-axis 6-vectors, x y z then rx ry rz, base_link axes.
      tasks.ee_pose.frame: {type: string, default: tool, choices: [tool, ft_frame, flange], read_only: true,
                            description: "frame the pose task controls; /qp_controller/target_pose and tasks.ee_pose.target are poses of this frame"}
      tasks.ee_pose.weight: {type: double_array, default: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0], unit: "1", size: [6], range: [0.0, 1.0e+6], read_only: false,
                             description: "w_k per axis (x y z rx ry rz), each in range"}
      tasks.ee_pose.stiffness: {type: double_array, default: [400.0, 400.0, 400.0, 400.0, 400.0, 400.0], unit: 1/s^2, size: [6], range: [0.0, 1.0e+5], read_only: false,
                                description: "lambda_k,2 per axis (eq. (19)), each in range"}
      tasks.ee_pose.damping: {type: double_array, default: [40.0, 40.0, 40.0, 40.0, 40.0, 40.0], unit: 1/s, size: [6], range: [0.0, 1.0e+3], read_only: false,
                              description: "lambda_k,1 per axis (eq. (19)), each in range; 2 sqrt(stiffness) is critical damping"}
      tasks.ee_pose.target: {type: double_array, default: [], unit: "m, 1", size: [0, 7], read_only: false,
                             description: "target pose x^o as [x y z qx qy qz qw] in base_link (quaternion norm within 1e-3 of 1); empty: the pose at the first joint state, and setting it empty later holds the current pose; /qp_controller/target_pose sets it too, the latest of the two wins"}
      # Task scaling of the pose target (control/task_scaling.py, issue 19): a target that follows the tool
      # (leash) and returns to the user's at bounded speed and acceleration. Off by default: the paper's
      # experiments and every result reported stay bit for bit what they were.
      tasks.ee_pose.scaling.enabled: {type: bool, default: false, read_only: false,
                                      description: "shape the pose task's target: a reference that stays within the tracking tolerances of the tool and returns to the user's target at no more than the max_return_* speeds; false: the user's target as given (the paper)"}
      tasks.ee_pose.scaling.max_return_speed: {type: double, default: 0.1, unit: m/s, range: [0.001, 2.0], read_only: false,
                                               description: "bound on the reference's linear speed on its way back to the target (after a push or hand guiding)"}
      tasks.ee_pose.scaling.max_return_angular_speed: {type: double, default: 0.5, unit: rad/s, range: [0.001, 5.0], read_only: false,
                                                       description: "bound on the reference's angular speed on its way back"}
      tasks.ee_pose.scaling.max_return_acceleration: {type: double, default: 0.5, unit: m/s^2, range: [0.001, 20.0], read_only: false,
                                                      description: "bound on the reference's linear acceleration (start and braking of the return)"}
      tasks.ee_pose.scaling.max_return_angular_acceleration: {type: double, default: 2.5, unit: rad/s^2, range: [0.001, 50.0], read_only: false,
                                                              description: "bound on the reference's angular acceleration"}
      tasks.ee_pose.scaling.tracking_tolerance: {type: double, default: 0.005, unit: m, range: [0.0001, 0.1], read_only: false,
                                                 description: "leash radius: the reference is kept this close to the tool; the task closes at most this at full gain, so tolerance * sqrt(stiffness) / e must stay below max_return_speed (checked)"}
      tasks.ee_pose.scaling.angular_tracking_tolerance: {type: double, default: 0.02, unit: rad, range: [0.0001, 0.5], read_only: false,
                                                         description: "angular leash radius, likewise against max_return_angular_speed (checked)"}
      # Posture (null-space) task, task 0 of eq. (24).
      tasks.posture.weight: {type: double, default: 0.01, unit: "1", range: [0.0, 1.0e+6], read_only: false,
                             description: "w_0, small against the pose task's weights so that the posture only uses the null space"}
      tasks.posture.stiffness: {type: double, default: 25.0, unit: 1/s^2, range: [0.0, 1.0e+5], read_only: false,
                                description: "lambda_0,2 of every joint (eq. (19))"}
      tasks.posture.damping: {type: double, default: 10.0, unit: 1/s, range: [0.0, 1.0e+3], read_only: false,
                              description: "lambda_0,1 of every joint (eq. (19)); 2 sqrt(stiffness) is critical damping"}
      tasks.posture.target: {type: double_array, default: [], unit: rad, size: [0, 7], read_only: false,
                             description: "reference posture q* (7 joint angles); empty: the configuration at the first joint state, and setting it empty later holds the current one"}
      # Collision reflexes (control/reflex.py, issue 19): thresholds on tau_hat_e and the contact force, latched until ~/clear_reflex.
      reflex.enabled: {type: bool, default: true, read_only: false,
                       description: "check every tick's tau_hat_e and contact force against the reflex thresholds; false: never latch (a latched reflex stays until cleared)"}
      reflex.reaction: {type: string, default: stop, choices: [stop, comply, none], read_only: false,
                        description: "what a latched reflex does at once: stop (hold the current pose stiffly: both targets from the state, both gammas 0 at once), comply (both gammas ramp to 1), none (report only); ~/clear_reflex ramps the gammas back to their parameters and takes the targets from the state"}
      reflex.joint_torque_thresholds: {type: double_array, default: [25.0, 30.0, 25.0, 25.0, 10.0, 10.0, 10.0], unit: N.m, size: [7], range: [0.1, 500.0], read_only: false,
                                       description: "a joint's |tau_hat_e_i| above its value latches the reflex (joint_1 .. joint_7); defaults: 2.5x (joints 1-4) and 2x (joints 5-7) the largest peaks of the paper's experiments (table1, table2, fig5: 5.3, 12.0, 1.4, 6.5, 0.8, 4.8, 0.04 N.m)"}
      reflex.contact_force_threshold: {type: double, default: 40.0, unit: N, range: [0.1, 5000.0], read_only: false,
                                       description: "the estimated contact force |F_hat| at the pose task's frame, F_hat = force part of (J^T)^+ tau_hat_e (damped), above this latches the reflex"}
      # Safety constraints (section II-C-1).
      constraints.torque_limit.fraction: {type: double, default: 1.0, unit: "1", range: [0.01, 1.0], read_only: false,
                                          description: "share of the actuator torque limit (MJCF effort limit, 39 / 9 N.m) the QP may command (eqs. (9)-(10))"}
      constraints.velocity_limit.fraction: {type: double, default: 0.8, unit: "1", range: [0.01, 1.0], read_only: false,
                                            description: "share of the joint speed limit (MJCF, 80 / 70 deg/s) the QP keeps to (eqs. (11)-(12))"}
      constraints.velocity_limit.gain: {type: double, default: 0.0, unit: 1/s, range: [0.0, 1.0e+4], read_only: false,
                                        description: "lambda_v of eq. (12); 0: 1/dt (the limit is reached in one tick)"}
      constraints.joint_limit.d_i: {type: double, default: 0.2, unit: rad, range: [0.001, 1.0], read_only: false,
                                    description: "influence distance d_i of the joint-limit velocity damper (eqs. (14)-(18)); must exceed d_s"}
      constraints.joint_limit.d_s: {type: double, default: 0.02, unit: rad, range: [0.0, 0.5], read_only: false,
                                    description: "safety distance d_s: a limited joint stays at least this far inside its range; must be below d_i"}
      constraints.joint_limit.xi_off: {type: double, default: 0.1, unit: rad/s, range: [0.0, 10.0], read_only: false,
                                       description: "xi_off of eq. (16): approach speed allowed on top of the speed at which d_i was crossed"}
      constraints.joint_limit.gain: {type: double, default: 0.0, unit: 1/s, range: [0.0, 1.0e+4], read_only: false,
                                     description: "lambda_theta of the damper; 0: 1/dt"}
      # Contact-force limit (control/constraints/force_limit.py, issue 19): one hard row on the estimated
      # contact force at a frame. Off by default: with it on at its defaults a 1.25 kg payload (Table I)
      # already makes an estimated force above activation_force, so the paper's runs would change.
      constraints.force_limit.enabled: {type: bool, default: false, read_only: false,
                                        description: "stack the contact-force limit row (last, after the joint-limit damper); live: added or dropped between ticks; false: the paper's constraints only"}
      constraints.force_limit.max_force: {type: double, default: 140.0, unit: N, range: [1.0, 1000.0], read_only: false,
                                          description: "F_max: the contact force (along the estimated contact direction) the QP may not command past; 140 N is ISO/TS 15066 Table A.2's quasi-static limit for hands and fingers, which the Gen3's torque limits often reach first: use 10-20 N for a task; must exceed activation_force"}
      constraints.force_limit.activation_force: {type: double, default: 10.0, unit: N, range: [0.1, 1000.0], read_only: false,
                                                 description: "below this estimated contact force ||(J^T)^+ tau_hat_e|| there is no row (its direction is noise there); must be below max_force, and above any steady non-contact force (a payload)"}
      constraints.force_limit.contact_stiffness: {type: double, default: 75000.0, unit: N/m, range: [100.0, 1.0e+7], read_only: false,
                                                  description: "k_e of the contact model F = k_e delta (75 N/mm: ISO/TS 15066, hands and fingers); a softer real contact is the conservative side (slower rise), a stiffer one may overshoot in the transient"}
      constraints.force_limit.gain: {type: double, default: 50.0, unit: 1/s, range: [0.1, 500.0], read_only: false,
                                     description: "omega: bandwidth of the critically damped force barrier; no first-contact overshoot while the approach speed stays below omega (max_force - activation_force) / contact_stiffness"}
      constraints.force_limit.frame: {type: string, default: tool, choices: [tool, ft_frame, flange], read_only: true,
                                      description: "frame whose contact force is estimated and limited (contact assumed at its origin)"}
      qp_solver: {type: string, default: osqp, choices: [osqp, daqp], read_only: true,
                  description: "QP back-end: osqp (ADMM, warm-started, sparsity reused) or daqp (dense dual active-set, exact; scripts/bench_qp --compare-solvers)"}
      wait_for_low_level: {type: bool, default: true, read_only: true,
                           description: "command only while /gen3/status reports LOW_LEVEL servoing (Kortex's cyclic stream, before and in torque mode: ~/start_torque_mode), idle before; false: answer every joint state (lockstep, where each state waits for its answer)"}
      use_external_torque: {type: bool, default: true, read_only: false,
                            description: "put tau_hat_e into the torque equation (10) and the gamma terms of (24); false: leave it out (the 'without' row of Table II)"}
      fallback.damping: {type: double_array, default: [4.0, 4.0, 4.0, 4.0, 1.0, 1.0, 1.0], unit: N.m.s/rad, size: [7], range: [0.0, 100.0], read_only: false,
                         description: "D of the fallback torque g - D qdot (clipped to the torque limits), commanded on a tick whose QP fails"}
      dt: {type: double, default: 0.001, unit: s, range: [0.0001, 0.1], read_only: true,
           description: "control period T_c (the joint-state period): gamma ramp step, default lambda_v and lambda_theta"}
      sync_timeout_s: {type: double, default: 0.0, unit: s, range: [0.0, 10.0], read_only: false,
                       description: "lockstep: hold a joint state until the tau_hat_e it pairs with (external_torque_pairing) arrives or this much wall time passes, then use the newest; 0: never wait, use the newest (realtime)"}
      external_torque_pairing: {type: string, default: same, choices: [same, previous], read_only: true,
                                description: "lockstep (sync_timeout_s > 0): the tau_hat_e a joint state waits for. same: the one stamped like it (no delay, estimator and controller in series); previous: the previous joint state's, one step old as in realtime (estimator and controller side by side, lockstep 1.3-1.5x faster; the first state gets 0)"}
      external_torque_timeout_s: {type: double, default: 0.02, unit: s, range: [0.001, 10.0], read_only: false,
                                  description: "a joint state stamped more than this after the newest tau_hat_e is controlled with tau_hat_e = 0 (flagged stale, warned)"}
      joint_state_timeout_s: {type: double, default: 0.1, unit: s, range: [0.001, 10.0], read_only: false,
                              description: "no joint state for this long (wall time) is flagged stale (no command is sent: the driver's watchdog takes over); a larger stamp gap restarts the controller (targets taken from the state are taken again)"}
