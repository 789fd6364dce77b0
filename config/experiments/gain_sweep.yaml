# `cardiac sweep` (the default sweep): every bundled heart bag x every controller x a small gain
# grid, 8 s of each bag (the shortest, short_heart, holds 8 s), through the offline core loop on
# a Dask LocalCluster (127.0.0.1).
# `experiment:` is the base of every case (the keys of any preset); `sweep:` lists the cases
# (src/heart_tracking_bringup/heart_tracking_bringup/sweep.py):
#   bags x controllers x the product of the grid axes that apply to the controller
#   (an axis NODE.PARAMETER applies to that controller's cases, or to every case when NODE is not
#   a controller), then `cases:` for extra ones ({bag, controller, parameters, label, graph}).
# 8 bags x (regulator 2 + MPC 2 + PD 2) = 48 cases. `suite.yaml` is the suite as such a sweep.
experiment:
  bag: 'bags/benchmark_heart'
  controller: 'output_regulator'
  controllers: ['output_regulator', 'mpc_controller', 'computed_torque_pd']
  duration: 8.0                 # simulated seconds per case (`--duration S`; 0 = each whole bag); at most the shortest bag's 8 s
  control_rate: 1000.0
  lockstep: true
  estimator_cycle: 1.0
  estimate_latency: 0.01
  transient_s: 2.0
  parameters: {}
sweep:
  bags:
    - 'bags/human_rest'
    - 'bags/pig_ventilated'
    - 'bags/tachycardia'
    - 'bags/apnoea'
    - 'bags/video_rate_25hz'
    - 'bags/benchmark_heart'
    - 'bags/short_heart'
    - 'bags/phantom_heart_p0_25hz'
  controllers: ['output_regulator', 'mpc_controller', 'computed_torque_pd']
  grid:
    output_regulator.feedback_natural_frequency: [100.0, 150.0]   # omega_n of K1 [rad/s] (150 = config)
    mpc_controller.tuned.acceleration_weight: [3.0e-10, 3.0e-9]     # r [s^4/m^2] (3e-10 = config)
    computed_torque_pd.feedback_natural_frequency: [100.0, 150.0] # omega_n of K_p [rad/s] (150 = config)
  cases: []
