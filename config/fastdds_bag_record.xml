<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS profile of `bag_record`: the default transports (shared memory and UDPv4), with a
     shared-memory listening port of 8192 messages instead of 512. The port queues what the
     recorder has not taken yet: 512 are 56 steps of the nine 1 kHz topics a bag of the graph
     holds, and past them the newest messages of every topic are lost; 8192 are 910 steps. Its
     health check waits 5 s instead of 1 s before the other processes take a recorder that has
     stopped taking for dead and drop all it has queued. Why, and what was measured:
     kinova_safe_compliance/tools/fastdds.py. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>ksc_recorder_shm</transport_id>
        <type>SHM</type>
        <port_queue_capacity>8192</port_queue_capacity>
        <healthy_check_timeout_ms>5000</healthy_check_timeout_ms>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>ksc_recorder_udp</transport_id>
        <type>UDPv4</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="kinova_safe_compliance_bag_record" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>ksc_recorder_shm</transport_id>
          <transport_id>ksc_recorder_udp</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
