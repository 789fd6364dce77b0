"""PHANToM 1.5 model (eq. 6, Tables 1-2): kinematics, dynamics, fixed-step integrator, and the lockstep dynamics simulator node."""
