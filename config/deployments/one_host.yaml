# The whole graph on one host (what `bringup` does without --deployment): shared memory, localhost
# discovery, the simulated F/T box on 127.0.0.1. docs/deployment.md has the layouts and figures.
deployment:
  transport: shm            # [shm | udp | auto] Fast DDS transports: shared memory only, fastest on one host
  discovery: localhost      # [localhost | subnet | static_peers] how the nodes find each other
  ft_box: pc                # host whose address the F/T box answers on
  hosts:
    pc:
      address: 127.0.0.1
      nodes: [wrench_publisher, torque_estimator, qp_controller, gen3_driver]
