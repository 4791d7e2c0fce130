# gen3_driver: the simulated Gen3 (MuJoCo) behind a Kortex-like torque-mode interface.
# Every parameter is declared (type, range, read-only) in msg_conventions/interfaces.yaml;
# the sources of the reality-gap defaults are in kinova_safe_compliance/sim/config.py.
gen3_driver:
  ros__parameters:
    clock_mode: realtime  # realtime: step every 1 ms of wall time; lockstep: step when the answering command arrived, publish /clock
    spin_mode: waitset  # waitset: the command subscription on one persistent wait set (1 kHz); executor: rclpy's executor for everything
    realtime_priority: 50  # SCHED_FIFO priority of the process's threads, the highest of the graph (0: normal; refused without CAP_SYS_NICE: logged)
    timing_log_file: ""  # per-step timing arrays (.npz) written here at shutdown, for scripts/bench; empty: off
    lockstep_timeout_s: 0.5  # [s] lockstep: wall time to wait for the command answering the current state before stepping without one (counted as missed)
    lockstep_min_subscribers: 1  # lockstep start gate: subscribers of /gen3/joint_states to wait for
    lockstep_wait_for_ft_client: true  # lockstep start gate: wait for an RDT client of the simulated box
    lockstep_start_settle_s: 0.5  # [s] lockstep start gate: held this long before state 0 (late readers)
    lockstep_start_timeout_s: 60.0  # [s] lockstep: state 0 unanswered this long ends the driver with code 2
    lockstep_recorder_lag_s: 0.0  # [s] lockstep: hold the step while a recorder (/bag_record/progress) is this far behind in simulation time; 0 = never wait
    status_rate_hz: 50.0  # [Hz] rate of /gen3/status
    scenario_file: ""  # YAML list of timed simulation actions (kinova_safe_compliance.sim.schedule); empty = none
    publish_ground_truth: true  # publish /sim/external_torque and /sim/ft_wrench every step (while subscribed)
    ft_box:
      enabled: true  # host the simulated ATI Net F/T box (RDT over UDP) fed with the simulated wrench
      address: 127.0.0.1  # IP address the simulated box binds
      network_namespace: ""  # Linux network namespace (ip netns) the box answers in, as a box on a host of its own; empty = the driver's
      port: 49152  # UDP port of the simulated box (ATI's RDT port; 0 = any free port)
      counts_per_force: 1000000.0  # [counts/N] cfgcpf of the simulated box
      counts_per_torque: 1000000.0  # [counts/(N.m)] cfgcpt of the simulated box
      allow_takeover: true  # a start from another RDT client takes the running stream, as on a real Net F/T; false: ignored and counted
    reality_gap: true  # master switch: false turns every effect off
    seed: 0  # seed of every random draw (model error, bias, noise)
    initial_position: [0.0, 0.26179939, 3.14159265, -2.26892803, 0.0, 0.95993109, 1.57079633]  # [rad] initial joint angles (gen3.xml home)
    friction:
      coulomb_large: 1.5  # [N.m] Coulomb level, large actuators (estimate)
      coulomb_small: 0.6  # [N.m] Coulomb level, small actuators (estimate)
      viscous_large: 0.5  # [N.m.s/rad] viscous coefficient, large (estimate)
      viscous_small: 0.25  # [N.m.s/rad] viscous coefficient, small (estimate)
      smoothing_velocity: 0.1  # [rad/s] v_s of tanh(q̇/v_s): width of the Coulomb sign change
    armature:
      large: 0.0193  # [kg.m^2] armature, joints 1-4 (MJCF)
      small: 0.015  # [kg.m^2] armature, joints 5-7 (MJCF)
    torque_sensor:
      noise_std_large: 0.1  # [N.m] white-noise std, large actuators
      noise_std_small: 0.05  # [N.m] white-noise std, small actuators
      bias_std_large: 0.5  # [N.m] std of the per-joint bias draw, large
      bias_std_small: 0.2  # [N.m] std of the per-joint bias draw, small
      bias: []  # [N.m] explicit per-joint bias; empty = drawn from seed
      feedback_sign: 1  # +1 = URDF joint-torque sign (kortex md §5), or -1
    encoder:
      resolution: 9.587379924285257e-05  # [rad] quantisation step; 0 = off
    model_error:
      mass_scale: 0.05  # relative half-range s of the mass factors
      com_offset: 0.005  # [m] half-range c of the COM shift per axis
    ft_sensor:
      force_noise_std: 0.1  # [N] force noise std per axis
      torque_noise_std: 0.002  # [N.m] torque noise std per axis
      force_bias: [0.4, -0.3, 1.2]  # [N] untared force offset
      torque_bias: [0.01, -0.008, 0.004]  # [N.m] untared torque offset
    position_loop:
      bandwidth_hz: 20.0  # [Hz] closed-loop natural frequency (estimate)
      damping_ratio: 1.0  # closed-loop damping ratio
    kortex:
      following_error_deg: 5.0  # [deg] FOLLOWING_ERROR threshold (UG85)
      max_velocity_large_deg_s: 120.0  # [deg/s] MAXIMUM_VELOCITY, large
      max_velocity_small_deg_s: 200.0  # [deg/s] MAXIMUM_VELOCITY, small
      max_torque_large: 104.5  # [N.m] MAXIMUM_TORQUE reading, large (UG85)
      max_torque_small: 51.3  # [N.m] MAXIMUM_TORQUE reading, small (UG85)
      watchdog_timeout: 0.02  # [s] silent stream in TORQUE -> WATCHDOG_TRIGGERED: 20 missed 1 kHz periods (Kortex gives no actuator period; libfranka's 20 lost packets in a row)
      switch_tolerance_deg: 0.5  # [deg] |commanded - measured| allowed when switching control mode (estimate, < 3 deg warning)
    scene:
      payload_mass: 1.25  # [kg] default payload mass (paper, Table I)
      payload_radius: 0.03  # [m] payload sphere radius (1.25 kg of lead); < 50 mm, so it never reaches the F/T sensor body
      weight_mass: 0.5  # [kg] default mass of the dropped weight
      weight_radius: 0.025  # [m] dropped weight sphere radius
