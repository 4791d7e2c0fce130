# Parameters of the wrench_publisher node (ros2 run kinova_safe_compliance wrench_publisher
# --ros-args --params-file config/wrench_publisher.yaml). Types, ranges and which ones may change
# live (ros2 param set) are declared in msg_conventions/interfaces.yaml.
wrench_publisher:                  # node name
  ros__parameters:                 # ROS 2 params-file key
    sensor_address: 127.0.0.1      # [IPv4 or host name] the box; the simulated one runs in gen3_driver
    sensor_port: 49152             # [UDP port] RDT server of the box
    device: net_ft                 # [net_ft | axia] status-word bit map of the box
    counts_per_force: 1000000.0    # [counts/N] cfgcpf of the box's active calibration
    counts_per_torque: 1000000.0   # [counts/(N.m)] cfgcpt of the box's active calibration
    frame_id: ft_frame             # [frame name] header.frame_id, the sensor's measuring frame
    poll_period_s: 0.0             # [s] 0 = publish every record as it arrives; > 0 = newest per period
    min_subscribers: 0             # [count] first start request once this many listen on /ft_sensor/wrench; 0 = at once
    realtime_priority: 42          # [SCHED_FIFO 0-98] below driver and controller, above the estimator (0: normal)
    silence_timeout_s: 0.1         # [s] no record this long = diagnostics ERROR, start re-sent, live
    stamp_mode: receive_time       # [receive_time | sequence] sequence for the simulated box in lockstep
    sequence_period_s: 0.00014285714285714287  # [s] per ft_sequence count: 1/7000 s (Net F/T rate)
    tool_mass_kg: 0.0              # [kg] tool beyond the sensor, weight subtracted (gravity from /ft_sensor/gravity), live; 0 = off
    tool_com_m: [0.0, 0.0, 0.0]    # [m] its centre of mass, x y z in ft_frame, live
