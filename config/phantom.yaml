# PHANToM 1.5 parameter set (paper Tables 1-2; limits: Maxon RE25 through the capstans).
# The wildcard node key gives every node the same robot: robot_sim (the plant) and the
# controllers (their model). For a model-mismatch experiment, override phantom.* on the
# controller node only, e.g. `-p phantom.inertia:=[...]` after this file.
/**:
  ros__parameters:
    phantom:
      l1: 0.215                     # link 1 length [m]
      l2: 0.170                     # link 2 length [m]
      # (I0, I1, I2, I3, I4, I5) [kg m^2], Table 2
      inertia: [28.328e-4, 11.319e-4, -3.9120e-4, 4.5615e-4, 24.264e-4, 9.3189e-4]
      gravity: [162.30e-4, 734.47e-4]   # (T0, T1) [N m], Table 2
      gravity_form: kinematic       # N3 = T1 sin t3 (y-up kinematics); 'paper_table': T1 cos t3
      torque_continuous: [0.38, 0.32, 0.32]   # [N m]
      torque_peak: [1.72, 1.44, 1.44]         # [N m], the plant saturates here
      joint_lower: [-1.0, -0.6, -0.8]         # [rad]
      joint_upper: [1.0, 1.2, 1.2]            # [rad]
