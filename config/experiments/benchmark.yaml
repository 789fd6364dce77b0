# Default experiment of `cardiac run` / `cardiac compare`: the 30 s benchmark heart bag, lockstep at 1 kHz.
# Keys: bag (heart bag; relative paths are taken from the working directory, then the workspace),
# controller, controllers (for compare), duration [s] (0 = the bag's duration), control_rate [Hz],
# lockstep, estimator_cycle [s], estimate_latency [s], transient_s [s] (scoring),
# parameters: {<node>: {<parameter>: value}} (applied after config/<node>.yaml).
experiment:
  bag: 'bags/benchmark_heart'
  controller: 'output_regulator'
  controllers: ['output_regulator', 'mpc_controller', 'computed_torque_pd']
  duration: 0.0
  control_rate: 1000.0
  lockstep: true
  estimator_cycle: 1.0
  estimate_latency: 0.01
  transient_s: 2.0
  parameters: {}
