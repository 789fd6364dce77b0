# frequency_estimator: once-per-cycle (w_r, w_c) fit (eq. 5) on /heart/poi -> /heart/frequencies
# (src/heart_motion_pkg/README.md). estimator_cycle and lockstep come from the runner.
frequency_estimator:
  ros__parameters:
    mode: 'varpro'                # 'varpro' or 'paper': selects the block below
    varpro:                       # sliding window, variable projection, gate per frequency
      window_s: 3.0               # shortest window [s] (one breathing period, up to max_window_s)
      min_window_s: 2.5           # no fit before this much data [s]
      n_r: 4                      # N_r
      n_c: 6                      # N_c
      n_h: 2                      # N_h
      start: 'spectral_search'    # first fit from a search of the data; 'given' = w_r_init / w_c_init
      w_r_init: 2.146             # [rad/s], used with start 'given'
      w_c_init: 12.591            # [rad/s]
      max_iterations: 30          # Levenberg-Marquardt iteration limit
    paper:                        # section IV.A: previous 1 s, seven harmonics, eq. (5) from x(0)
      window_s: 1.0
      min_window_s: 1.0
      n_r: 2
      n_c: 3
      n_h: 1
      start: 'given'              # paper mode needs 'given': x(0) = [w_r_init, w_c_init, 0, ...]
      w_r_init: 2.146
      w_c_init: 12.591
      max_iterations: 200
    window_periods: 1.0           # varpro: window = this many periods of the last good w_r ...
    max_window_s: 8.0             # ... up to this [s]
    min_window_periods: 0.8       # varpro: w_r accepted only if the window spans this many periods
    w_r_band: [0.6, 4.0]          # plausible w_r [rad/s]
    w_c_band: [5.0, 20.0]         # plausible w_c [rad/s]
    max_w_r_std: 0.1              # [rad/s]
    max_w_c_std: 0.05             # [rad/s]
    max_w_r_jump: 0.3             # [rad/s per cycle]
    max_w_c_jump: 0.5             # [rad/s per cycle]
    estimator_cycle: 1.0          # [s]
    lockstep: true
    report_fit_time: false
    stats_file: ''
