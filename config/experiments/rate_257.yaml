# Control at the heart data rate (257 Hz) instead of 1 kHz, benchmark heart.
experiment:
  bag: 'bags/benchmark_heart'
  controller: 'output_regulator'
  controllers: ['output_regulator', 'mpc_controller']
  duration: 0.0
  control_rate: 257.0
  lockstep: true
  estimator_cycle: 1.0
  estimate_latency: 0.01
  transient_s: 2.0
  parameters: {}
