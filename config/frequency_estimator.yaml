# frequency_estimator: once-per-cycle (w_r, w_c) fit (eq. 5) on /heart/poi -> /heart/frequencies
# (src/heart_motion_pkg/README.md). estimator_cycle and lockstep come from the runner.
frequency_estimator:
  ros__parameters:
    mode: 'varpro'                # 'varpro' or 'paper': selects the block below
    varpro:                       # sliding window, variable projection, gate per frequency
      window_s: 3.0               # shortest window [s] (one breathing period, up to max_window_s)
      min_window_s: 2.0           # no fit before this much data [s] (2.5 until 2026-12-23: first w_c at 3 s)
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
    window_periods: 2.0           # varpro: tracking window = this many periods of the last good w_r ...
    max_window_s: 21.0            # ... up to this [s] (also the buffer: two breaths at 0.6 rad/s)
    min_window_periods: 0.8       # varpro: a tracked w_r needs a window of this many periods
    claim_breaths: 2.0            # varpro: w_r first claimed (or claimed again) from this many breaths
    heart_periods: 4.0            # varpro: w_c window = this many cardiac periods (>= window_s)
    acquisition_window_s: 6.0     # varpro: data searched for w_c (harmonic sum of the velocity spectrum) [s]
    absence_window_s: 8.0         # varpro: 'absent' when this much data holds no breathing [s] ...
    absent_slow_share: 0.05       # ... i.e. less than this share of the motion is slower than the heart
    min_breathing_share: 0.2      # varpro: a w_r counts if its harmonics explain this share of the non-cardiac motion
    recent_weight_power: 4.0      # varpro: tracking fits weight samples by u^p (u = 0 .. 1 over the window)
    max_held_cycles: 2            # varpro: rejected this many cycles in a row -> searched for again
    fit_rate_hz: 40.0             # varpro: block-average the samples to at least this rate [Hz]
    w_r_band: [0.6, 4.0]          # plausible w_r [rad/s]
    w_c_band: [5.0, 20.0]         # plausible w_c [rad/s]
    max_w_r_std: 0.1              # [rad/s]
    max_w_c_std: 0.05             # [rad/s]
    short_window_max_w_c_std: 0.02  # varpro: a w_c claimed from less than window_s of data needs this std [rad/s]
    max_w_r_jump: 0.3             # [rad/s per cycle]
    max_w_c_jump: 0.5             # [rad/s per cycle]
    estimator_cycle: 1.0          # [s]
    lockstep: true
    min_estimate_subscribers: 0   # when stopped, first wait (5 s at most) for this many /heart/frequencies subscribers
    report_fit_time: false
    stats_file: ''
