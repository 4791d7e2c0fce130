# The F/T box on a host of its own, as a real ATI Net F/T is (its own Ethernet port on the switch).
# The box host runs no node: with a real box, give its address here (or `bringup --ft-address`);
# in the test bed the simulated box answers in that host's namespace (`bringup --ft-box-netns`).
deployment:
  transport: udp            # [shm | udp | auto] UDPv4 only (docs/deployment.md)
  discovery: subnet         # [localhost | subnet | static_peers]
  ft_box: ftbox             # host whose address the F/T box answers on
  hosts:
    robot:
      address: 10.77.0.1
      nodes: [gen3_driver]
    control:
      address: 10.77.0.2
      nodes: [wrench_publisher, torque_estimator, qp_controller]
    ftbox:
      address: 10.77.0.3
      nodes: []
