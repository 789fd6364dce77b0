# output_regulator: the output regulator of section III (src/regulator_pkg/README.md). Common
# parameters (control_rate, lockstep, estimator_cycle, estimate_latency) and phantom.* come from
# the runner / config/phantom.yaml.
output_regulator:
  ros__parameters:
    mode: 'default'                 # 'default' or 'paper': selects the block below
    default:                        # issue 9: chosen by benchmarks/bench_output_regulator.py --ablation
      n_respiratory: 4              # N_r: harmonics i w_r
      n_cardiac: 6                  # N_c: harmonics j w_c
      n_coupled: 3                  # N_h: pairs m w_c -+ w_r (16 harmonics in all)
      n_cardiac_without_breathing: 10  # no breathing (estimator: absent): cardiac harmonics 1..10 instead (issue 9)
      observer_design: 'kalman'     # steady-state discrete Kalman filter for the measured sensor interval
      engagement: 'data'            # follow the POI until an estimate fits w_c; 'auto': below 80 Hz the Kalman drift observer instead
      max_noise_gain: 10.0          # a design passes if radius < 1 and RMS state error per unit noise <= this
      observer_decay_rate: 5.0      # Kalman bandwidth [1/s] (process / measurement noise ratio)
      observer_initial_decay_rate: 5.0  # [1/s] (no ramp: the Kalman start replaces it)
      observer_settling_time: 0.0   # ramp length [s]
      margin_selection_ratio: 0.9   # engaged: the wide (or default) model takes over once it predicts the samples below 0.9 x the other's RMS miss (margin_selection_dwell)
      previous_cycle_weight: 0.5    # sensors below previous_cycle_max_rate: the reference is the mean of the internal model and the previous heart cycle
    paper:                          # section IV: seven harmonics; the paper gives no observer gain
      n_respiratory: 2
      n_cardiac: 3
      n_coupled: 1
      n_cardiac_without_breathing: 0
      observer_design: 'modal'      # every pole shifted left by the decay rate (as before issue 9)
      engagement: 'initial'         # runs on initial_w_r / initial_w_c from the first sample
      max_noise_gain: 10000.0       # its 7-harmonic gain at 6 1/s: 330 at 257 Hz
      observer_decay_rate: 6.0      # fastest constant rate within the continuous torque limits (1 s LM fit)
      observer_initial_decay_rate: 6.0
      observer_settling_time: 0.0
      margin_selection_ratio: 0.0   # off: the margin stays nyquist_margin
      previous_cycle_weight: 0.0    # off: the internal model's reference alone
    adaptive_bandwidth_max: 8.0     # Kalman, sensors >= adaptive_min_rate: process noise x s^2, s <= this, while the innovations are correlated (1 = off)
    adaptive_bandwidth_ratio: 0.2   # s = sqrt(correlated / white innovation power / this) (0.5 until 2026-12-22)
    adaptive_min_rate: 50.0         # [Hz] slower sensors keep the steady design (at 25-30 Hz it cost accuracy)
    min_separation: 0.2             # oscillators closer than this are merged [rad/s]
    internal_model: 'exact'         # 'exact' (eqs. 34-41) or 'linearised' (joint-space oscillators)
    initial_w_r: 2.146              # [rad/s] paper: until the first usable estimate; default: a hint only
    initial_w_c: 12.591             # [rad/s]
    hint_w_c_tolerance: 0.01        # 'data': a first fitted w_c within 1 % of initial_w_c confirms the configured w_r (selective: a w_c the data do not fit is never confirmed)
    hint_decay_rate: 1.5            # [1/s] once confirmed, the observer's decay rate ramps to this (less torque noise)
    hint_settling_time: 3.0         # [s] that ramp
    hint_confirmation_ratio: 0.0    # option ('data', >= 80 Hz): engage on the initial frequencies once, after 2 s, the observer predicts the samples this much better (RMS) than the follower; 0 = off (not selective)
    hold_decay_rate: 200.0          # before engagement: natural frequency of the POI follower [1/s] (sampled: error x exp(-d T) per interval)
    hold_extrapolation_gain: 0.5    # sensors slower than the next: each sample blends the follower to the line with this x its slope (0 = off)
    hold_extrapolation_max_rate: 80.0  # [Hz]
    hold_slope_decay_rate: 150.0    # [1/s] POI follower: low-pass of the measured velocity it feeds forward (raw at <= 150 Hz sensors)
    hold_max_acceleration: 16.0     # [m/s^2] POI follower: commanded acceleration limit per axis (noise spikes), and its braking in a data gap
    engagement_blend_duration: 0.5  # engagement: blend follower -> model [s]; only the next intervals once the Kalman start was replayed over this long
    engagement_blend_min_samples: 5   # ... lasting at least this many sensor intervals (0.2 s at 25 Hz)
    engagement_replay_samples: 32   # 'data': at engagement the Kalman start is replayed over the last 32-64 samples (0 = off)
    drift_decay_rate: 20.0          # Kalman: drift oscillator's bandwidth [1/s] (0 = none) while no breathing is modelled
    drift_breathing_decay_rate: 20.0  # [1/s] once the respiratory harmonics run
    drift_acquisition_decay_rate: 60.0  # [1/s] 'observer'/'auto': the drift's bandwidth before w_c is known
    drift_frequency: 0.05           # [rad/s] drift oscillator (driven in its velocity: ~ integrated random walk)
    breathing_harmonics_min_rate: 50.0  # [Hz] slower sensors (drift on): the drift follows the breathing, respiratory and coupled harmonics left out
    nyquist_margin: 0.8             # oscillators above this fraction of the sensor's Nyquist frequency are left out
    wide_nyquist_margin: 0.97       # ... in the wide model, chosen when it predicts the samples better (a phantom, a paced heart: its sharp beat's 7th-8th harmonics at 25 Hz)
    margin_selection_dwell: 0.5     # [s] the other model must predict better this long before it takes over
    previous_cycle_max_rate: 80.0   # [Hz] the previous cycle enters the reference only below this sensor rate
    previous_cycle_smoothing_s: 0.035  # [s] centred moving average of the previous cycle (as the MPC's tuned mode)
    observer_prior_variance: 100.0  # Kalman start: prior variance of a joining harmonic [noise variances]
    observer_frequency_exponent: 0.0  # Kalman bandwidth of a harmonic: decay x (Omega / 1 Hz)^this
    max_innovation: 0.01            # an observer this far from a sample [m] is restarted from it
    feedback_natural_frequency: 150.0  # K1 = -omega_n^2 M(0) [rad/s] (eq. 42)
    feedback_damping_ratio: 1.0     # K2 = -2 zeta omega_n M(0)
    command_lead_periods: 0.5       # feedforward evaluated at t_k + this / control_rate
    soft_start_duration: 1.0        # reference blend after the first heart sample [s]
    max_correction_interval: 0.02   # a sample's observer error is held at most this long [s] (Kalman: >= 1.5 intervals)
    w_r_range: [0.2, 6.0]           # plausible w_r [rad/s]
    w_c_range: [2.0, 40.0]          # plausible w_c [rad/s]
