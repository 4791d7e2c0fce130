# As deployed: the arm's controller box ("robot": the simulated Gen3 and its F/T box) and the PC
# that estimates and controls ("control"). On two real machines, change the addresses and run
# `bringup --deployment config/deployments/two_hosts.yaml` on each (it finds its host by address).
deployment:
  transport: udp            # [shm | udp | auto] UDPv4 only, also between the nodes of one host (docs/deployment.md)
  discovery: subnet         # [localhost | subnet | static_peers] multicast; static_peers where multicast is blocked
  ft_box: robot             # host whose address the F/T box answers on
  hosts:
    robot:
      address: 10.77.0.1
      nodes: [gen3_driver]
    control:
      address: 10.77.0.2
      nodes: [wrench_publisher, torque_estimator, qp_controller]
