# Quick check: the 8 s short heart bag (first 8 s of the benchmark heart), lockstep at 1 kHz.
experiment:
  bag: 'bags/short_heart'
  controller: 'output_regulator'
  controllers: ['output_regulator', 'mpc_controller', 'computed_torque_pd']
  duration: 0.0
  control_rate: 1000.0
  lockstep: true
  estimator_cycle: 1.0
  estimate_latency: 0.01
  transient_s: 2.0
  parameters: {}
