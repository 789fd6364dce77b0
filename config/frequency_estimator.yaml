# frequency_estimator: once-per-cycle (w_r, w_c) fit (eq. 5) on /heart/poi -> /heart/frequencies.
# 0 / -1 values take the mode's defaults (see heart_motion_pkg.core.frequency_estimator).
frequency_estimator:
  ros__parameters:
    mode: 'varpro'            # 'varpro' (default) or 'paper' (section IV.A: 1 s window, 7 harmonics)
    window_s: 0.0             # varpro 3.0 s, paper 1.0 s
    min_window_s: 0.0         # varpro 2.5 s
    n_r: -1                   # varpro 4, paper 2
    n_c: -1                   # varpro 6, paper 3
    n_h: -1                   # varpro 2, paper 1
    w_r_init: 0.0             # [rad/s]; 0 = varpro: spectral peak of the data, paper: 2.146
    w_c_init: 0.0             # [rad/s]; 0 = varpro: spectral peak of the data, paper: 12.591
    w_r_band: [0.6, 4.0]      # plausible w_r [rad/s]
    w_c_band: [5.0, 20.0]     # plausible w_c [rad/s]
    max_w_r_std: 0.1          # [rad/s]
    max_w_c_std: 0.05         # [rad/s]
    max_w_r_jump: 0.3         # [rad/s per cycle]
    max_w_c_jump: 0.5         # [rad/s per cycle]
    max_iterations: 0         # varpro 30, paper 200
    estimator_cycle: 1.0      # [s]
    lockstep: true
    report_fit_time: false
    stats_file: ''
