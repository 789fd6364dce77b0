"""ROS-free core (numpy/scipy only): the controller protocol, the one lockstep loop, the PD baseline."""
