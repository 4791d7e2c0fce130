"""The package's ROS tools: bringup (and its supervision), bag_record, bag_replay, the bench and
the scripts' checks (check_ft_path, measure_driver_rate, read_netft, record_bags)."""
