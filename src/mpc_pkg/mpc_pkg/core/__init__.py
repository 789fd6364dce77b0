"""ROS-free core (numpy/scipy only)."""
