# output_regulator: the output regulator of section III (src/regulator_pkg/README.md). Common
# parameters (control_rate, lockstep, estimator_cycle, estimate_latency) and phantom.* come from
# the runner / config/phantom.yaml.
output_regulator:
  ros__parameters:
    mode: 'default'                 # 'default' or 'paper': selects the block below
    default:                        # chosen by benchmarks/bench_output_regulator.py --sweep
      n_respiratory: 4              # N_r: harmonics i w_r
      n_cardiac: 6                  # N_c: harmonics j w_c
      n_coupled: 3                  # N_h: pairs m w_c -+ w_r (16 harmonics in all)
      observer_decay_rate: 1.0      # observer poles = exosystem poles - this [1/s] (eq. 43), after the ramp
      observer_initial_decay_rate: 2.5  # [1/s] at the first heart sample, ramping (quintic) to the above
      observer_settling_time: 6.0   # length of that ramp [s] (0 = constant observer_decay_rate)
    paper:                          # section IV: seven harmonics; the paper gives no observer gain
      n_respiratory: 2
      n_cardiac: 3
      n_coupled: 1
      observer_decay_rate: 6.0      # fastest constant rate within the continuous torque limits (1 s LM fit)
      observer_initial_decay_rate: 6.0
      observer_settling_time: 0.0
    min_separation: 0.2             # oscillators closer than this are merged [rad/s]
    internal_model: 'exact'         # 'exact' (eqs. 34-41) or 'linearised' (joint-space oscillators)
    initial_w_r: 2.146              # [rad/s] until the first usable estimate (section IV.A)
    initial_w_c: 12.591             # [rad/s]
    feedback_natural_frequency: 150.0  # K1 = -omega_n^2 M(0) [rad/s] (eq. 42)
    feedback_damping_ratio: 1.0     # K2 = -2 zeta omega_n M(0)
    command_lead_periods: 0.5       # feedforward evaluated at t_k + this / control_rate
    soft_start_duration: 1.0        # reference blend after the first heart sample [s]
    max_correction_interval: 0.02   # a sample's observer error is held at most this long [s]
    w_r_range: [0.2, 6.0]           # plausible w_r [rad/s]
    w_c_range: [2.0, 40.0]          # plausible w_c [rad/s]
