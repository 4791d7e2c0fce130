# Written by scripts/record_bags: what each bag holds; test/bags/test_committed_bags.py checks it.
gamma_switch:
  what: 'gamma switching: 1.25 kg payload, torque mode at 0.1 s with tasks.posture.gamma = 0 (the posture task resists
    tau_hat_e), pose task stiff (gamma 0); a 15 N push on the forearm at 0.8-1.1 s; tasks.posture.gamma set to 1
    through the parameter service (/qp_controller/set_parameters) when the simulation clock passes 1.3 s (ramped
    over 0.2 s); the same push at 1.8-2.1 s, now yielded to in the null space.'
  scenario:
  - {t: 0.0, action: attach_payload, mass: 1.25}
  - {t: 0.1, action: start_torque_mode}
  - t: 0.8
    action: apply_wrench
    body: forearm_link
    force: [0.0, 15.0, 0.0]
    duration: 0.3
  - t: 1.8
    action: apply_wrench
    body: forearm_link
    force: [0.0, 15.0, 0.0]
    duration: 0.3
  - {t: 2.5, action: end}
  parameters:
    qp_controller: {tasks.posture.gamma: 0.0, tasks.ee_pose.gamma: 0.0}
  topics: [/gen3/joint_states, /ft_sensor/wrench, /torque_estimator/external_torque, /gen3/joint_command, /sim/external_torque]
  wall_time_s: 24.3
  size_bytes: 1187261
  replay_bit_for_bit: 2500 of 2500 /torque_estimator/external_torque messages
  estimator_fingerprint: sha256:cec46d77f265c304
  counts: {/gen3/joint_states: 2500, /ft_sensor/wrench: 2500, /torque_estimator/external_torque: 2500, /gen3/joint_command: 2500,
    /sim/external_torque: 2500}
  duration_s: 2.499
  max_abs_joint_velocity_rad_s: [0.196463, 0.039275, 0.180497, 0.031416, 0.024791, 0.032535, 0.021668]
  rmse_tau_hat_e_vs_truth_Nm: 0.767795258
  switch: {t: 1.3, node: qp_controller, name: tasks.posture.gamma, value: 1.0, requested_at_sim_s: 1.3, answered_at_sim_s: 1.305,
    successful: true}
impact_ki_0.5:
  what: 'Fig. 2 left: a 1.25 kg weight dropped from 0.1 m onto the tool (sensor) at t = 0.5 s, arm held in position
    mode, K_I = 0.5: the residual is far too slow for the impact; the fused estimate follows the F/T sensor through
    its high-pass.'
  scenario:
  - {t: 0.5, action: drop_weight, mass: 1.25, height: 0.1}
  - {t: 2.0, action: end}
  parameters:
    gen3_driver:
      initial_position: &id001 [0.0, 0.0, 3.14159265, -1.6, 0.0, 1.6, 1.57079633]
    torque_estimator: {residual_gain: 0.5}
  topics: [/gen3/joint_states, /ft_sensor/wrench, /torque_estimator/external_torque, /torque_estimator/residual,
    /torque_estimator/ee_wrench, /sim/external_torque, /sim/ft_wrench]
  wall_time_s: 26.8
  size_bytes: 1170273
  replay_bit_for_bit: 2000 of 2000 /torque_estimator/external_torque messages
  estimator_fingerprint: sha256:cec46d77f265c304
  counts: {/gen3/joint_states: 2000, /ft_sensor/wrench: 2000, /torque_estimator/external_torque: 2000, /torque_estimator/residual: 2000,
    /torque_estimator/ee_wrench: 2000, /sim/external_torque: 2000, /sim/ft_wrench: 2000}
  duration_s: 1.999
  max_abs_joint_velocity_rad_s: [0.001925, 0.00873, 0.004031, 0.458278, 0.005223, 0.277749, 0.001439]
  rmse_tau_hat_e_vs_truth_Nm: 0.294923666
  rmse_residual_vs_truth_Nm: 1.995996188
impact_ki_10:
  what: 'Fig. 2 right: the same drop with K_I = 10: the residual catches up within ~0.3 s; fused and raw F/T agree
    through the impact.'
  scenario:
  - {t: 0.5, action: drop_weight, mass: 1.25, height: 0.1}
  - {t: 2.0, action: end}
  parameters:
    gen3_driver:
      initial_position: *id001
    torque_estimator: {residual_gain: 10.0}
  topics: [/gen3/joint_states, /ft_sensor/wrench, /torque_estimator/external_torque, /torque_estimator/residual,
    /torque_estimator/ee_wrench, /sim/external_torque, /sim/ft_wrench]
  wall_time_s: 24.6
  size_bytes: 1170215
  replay_bit_for_bit: 2000 of 2000 /torque_estimator/external_torque messages
  estimator_fingerprint: sha256:cec46d77f265c304
  counts: {/gen3/joint_states: 2000, /ft_sensor/wrench: 2000, /torque_estimator/external_torque: 2000, /torque_estimator/residual: 2000,
    /torque_estimator/ee_wrench: 2000, /sim/external_torque: 2000, /sim/ft_wrench: 2000}
  duration_s: 1.999
  max_abs_joint_velocity_rad_s: [0.001925, 0.00873, 0.004031, 0.458278, 0.005223, 0.277749, 0.001439]
  rmse_tau_hat_e_vs_truth_Nm: 0.751747053
  rmse_residual_vs_truth_Nm: 1.706827532
table1_trial:
  what: 'Table I trial 0 of the table1 experiment (scripts/reproduce table1, config/experiments.yaml): torque offsets
    calibrated and a 1.25 kg payload attached at t = 0, position hold for 1 s (the residual settles, K_I = 10),
    then torque mode with the compliant controller of the table1 settings (gamma 1, pose stiffness 100 1/s^2): the
    arm falls under the payload; scored over the 1 s fall window. The experiment''s scores of this trial are in
    table1_trial.results.json.'
  scenario:
  - {t: 0.0, action: calibrate_torque_offsets}
  - {t: 0.0, action: attach_payload, mass: 1.25}
  - {t: 1.0, action: start_torque_mode}
  - {t: 2.01, action: end}
  parameters:
    gen3_driver:
      seed: 1
      initial_position: [0.0023643249400513433, 0.7900927392651871, 3.070424572543927, -1.7102701105725513, -0.03763370959790291,
        1.5846652897945153, 1.6363368487640884]
    torque_estimator: {residual_gain: 10.0}
    qp_controller:
      tasks.ee_pose.gamma: 1.0
      tasks.posture.gamma: 1.0
      tasks.ee_pose.stiffness: [100.0, 100.0, 100.0, 100.0, 100.0, 100.0]
      tasks.ee_pose.damping: [20.0, 20.0, 20.0, 20.0, 20.0, 20.0]
  topics: [/gen3/joint_states, /ft_sensor/wrench, /torque_estimator/residual, /torque_estimator/ft_filtered, /torque_estimator/external_torque,
    /torque_estimator/ee_wrench, /sim/ft_wrench, /sim/external_torque]
  wall_time_s: 86.9
  size_bytes: 1417567
  replay_bit_for_bit: 2010 of 2010 /torque_estimator/external_torque messages
  estimator_fingerprint: sha256:cec46d77f265c304
  counts: {/gen3/joint_states: 2010, /ft_sensor/wrench: 2010, /torque_estimator/residual: 2010, /torque_estimator/ft_filtered: 2010,
    /torque_estimator/external_torque: 2010, /torque_estimator/ee_wrench: 2010, /sim/ft_wrench: 2010, /sim/external_torque: 2010}
  duration_s: 2.009
  max_abs_joint_velocity_rad_s: [0.005578, 0.08334, 0.004293, 0.196023, 0.028867, 0.95618, 0.003125]
  rmse_tau_hat_e_vs_truth_Nm: 0.070835789
  rmse_residual_vs_truth_Nm: 0.692058821
  experiment_results: table1_trial.results.json
velocity_limit:
  what: 'Table II-like velocity-limit trial: torque mode at 0.2 s with a compliant pose task (gamma = 1, stiffness
    25), the QP''s velocity limit at 30 % of the joint speed limits (24 deg/s joints 1-4, 21 deg/s 5-7), and a 1.25
    kg weight dropped from 0.1 m onto the tool at 0.4 s: the impact drives joints 2, 4 and 6 to the limit, which
    holds (within a few %) because tau_hat_e is in the QP. /qp_controller/status shows the active constraints.'
  scenario:
  - {t: 0.2, action: start_torque_mode}
  - {t: 0.4, action: drop_weight, mass: 1.25, height: 0.1}
  - {t: 1.6, action: end}
  parameters:
    gen3_driver:
      initial_position: *id001
    qp_controller:
      tasks.ee_pose.gamma: 1.0
      tasks.posture.gamma: 1.0
      tasks.ee_pose.stiffness: [25.0, 25.0, 25.0, 25.0, 25.0, 25.0]
      tasks.ee_pose.damping: [10.0, 10.0, 10.0, 10.0, 10.0, 10.0]
      constraints.velocity_limit.fraction: 0.3
  topics: [/gen3/joint_states, /ft_sensor/wrench, /torque_estimator/external_torque, /gen3/joint_command, /sim/external_torque,
    /qp_controller/status]
  wall_time_s: 18.2
  size_bytes: 741143
  replay_bit_for_bit: 1600 of 1600 /torque_estimator/external_torque messages
  estimator_fingerprint: sha256:cec46d77f265c304
  counts: {/gen3/joint_states: 1600, /ft_sensor/wrench: 1600, /torque_estimator/external_torque: 1600, /gen3/joint_command: 1600,
    /sim/external_torque: 1600, /qp_controller/status: 558}
  duration_s: 1.599
  max_abs_joint_velocity_rad_s: [0.012908, 0.373584, 0.01993, 0.42861, 0.01022, 0.360599, 0.002233]
  rmse_tau_hat_e_vs_truth_Nm: 0.742461719
