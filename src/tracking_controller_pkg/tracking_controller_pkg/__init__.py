"""Controller interface of the PHANToM: the TrackingController protocol, the controller node base, the lockstep loop and its test harness, and the computed-torque PD baseline."""
