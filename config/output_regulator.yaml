# output_regulator: the output regulator of section III (docs/regulator.md). Common parameters
# (control_rate, lockstep, estimator_cycle, estimate_latency) and phantom.* come from the runner /
# config/phantom.yaml. Orders chosen by measurement on bags/benchmark_heart
# (benchmarks/bench_output_regulator.py --sweep).
output_regulator:
  ros__parameters:
    mode: 'default'                 # 'default' (N_r, N_c, N_h = 4, 6, 3) or 'paper' (2, 3, 1: seven harmonics)
    n_respiratory: -1               # N_r; -1 = the mode's value
    n_cardiac: -1                   # N_c
    n_coupled: -1                   # N_h (pairs m w_c -+ w_r)
    min_separation: 0.2             # oscillators closer than this are merged [rad/s]
    internal_model: 'exact'         # 'exact' (eqs. 34-41) or 'linearised' (joint-space oscillators)
    initial_w_r: 2.146              # [rad/s] until the first usable estimate (section IV.A)
    initial_w_c: 12.591             # [rad/s]
    observer_decay_rate: 2.0        # observer poles = exosystem poles - this [1/s] (eq. 43)
    feedback_natural_frequency: 150.0  # K1 = -omega_n^2 M(0) [rad/s] (eq. 42)
    feedback_damping_ratio: 1.0     # K2 = -2 zeta omega_n M(0)
    command_lead_periods: 0.5       # feedforward evaluated at t_k + this / control_rate
    soft_start_duration: 1.0        # reference blend after the first heart sample [s]
    max_correction_interval: 0.02   # a sample's observer error is held at most this long [s]
    w_r_range: [0.2, 6.0]           # plausible w_r [rad/s]
    w_c_range: [2.0, 40.0]          # plausible w_c [rad/s]
