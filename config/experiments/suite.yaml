# `cardiac suite`: every controller on every bundled heart bag -- the realistic synthetic suite
# (bags/README.md), the paper-like benchmark and the recorded phantom -- through the offline core
# loop (equal to the lockstep graph; `--graph` runs the real ROS graph instead).
# `experiment:` is the base of every case (the keys of any preset in this directory, so
# `cardiac run --preset suite` also works: it runs the base bag); `suite:` lists the cases:
#   bags x controllers (every pair), then `cases:` for extra or tuned ones, each
#   {bag: <dir>, controller: <name>, parameters: {<node>: {<parameter>: value}}, label: <text>}
#   (parameters are applied after the base's, before the command line's --set).
experiment:
  bag: 'bags/benchmark_heart'
  controller: 'output_regulator'
  controllers: ['output_regulator', 'mpc_controller', 'computed_torque_pd']
  duration: 0.0                 # 0 = each bag's whole duration (`cardiac suite --duration S` cuts)
  control_rate: 1000.0
  lockstep: true
  estimator_cycle: 1.0
  estimate_latency: 0.01
  transient_s: 2.0
  parameters: {}
suite:
  bags:
    - 'bags/human_rest'             # 100 Hz, 70 bpm, HRV, ectopic beat, outliers
    - 'bags/pig_ventilated'         # 60 Hz, 115 bpm, ventilator
    - 'bags/tachycardia'            # 500 Hz, 160 bpm
    - 'bags/apnoea'                 # 30 Hz, breathing stops at 6.67 s
    - 'bags/video_rate_25hz'        # 25 Hz video-rate sensor
    - 'bags/benchmark_heart'        # 257 Hz, the paper-like benchmark
    - 'bags/short_heart'            # its first 8 s
    - 'bags/phantom_heart_p0_25hz'  # recorded phantom, 25 Hz, no truth: scored against the measured POI
  controllers: ['output_regulator', 'mpc_controller', 'computed_torque_pd']
  cases: []
