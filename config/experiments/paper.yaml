# The paper's section IV set-up: 1 s estimator window (mode 'paper'), seven-harmonic regulator,
# GPC-style MPC, on the benchmark heart at 1 kHz.
experiment:
  bag: 'bags/benchmark_heart'
  controller: 'output_regulator'
  controllers: ['output_regulator', 'mpc_controller']
  duration: 0.0
  control_rate: 1000.0
  lockstep: true
  estimator_cycle: 1.0
  estimate_latency: 0.01
  transient_s: 2.0
  parameters:
    frequency_estimator: {mode: 'paper'}
    output_regulator: {mode: 'paper'}
    mpc_controller: {mode: 'paper'}
