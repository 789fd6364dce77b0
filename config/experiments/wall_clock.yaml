# Wall-clock experiment (latency and jitter measurement; not deterministic): robot_sim on a 1 kHz
# timer with its plant locked to the wall clock, every node free-running.
# Over DDS a command reaches the robot 2-5 ms after the state it answers (p50 1.9 ms, p99 5.4 ms
# here), which the lockstep gains do not tolerate (they diverged): the regulator's feedback is
# slowed from omega_n = 150 to 20 rad/s (40 still diverged in 3 of 6 runs) and the MPC's input
# weight raised from 3e-10 to 1e-7 s^4/m^2. Measured with
# `cardiac run --preset wall_clock --bag bags/short_heart` on a 2-core machine, RMS after 2 s:
# regulator 0.22, 0.25, 1.02 mm (three runs), MPC 0.68, 1.06 mm. Not deterministic: starved
# processes still cause bursts; lockstep is the mode for results.
experiment:
  bag: 'bags/benchmark_heart'
  controller: 'output_regulator'
  controllers: ['output_regulator', 'mpc_controller']
  duration: 0.0
  control_rate: 1000.0
  lockstep: false
  estimator_cycle: 1.0
  estimate_latency: 0.01
  transient_s: 2.0
  parameters:
    output_regulator:
      feedback_natural_frequency: 20.0
    mpc_controller:
      tuned.acceleration_weight: 1.0e-7
