# mpc_controller: receding-horizon MPC baseline with previous-cycle heart prediction (src/mpc_pkg/README.md).
# Cost per axis over the horizon (N = round(horizon_s * control_rate) steps):
#   J = q sum_j |y_hat(t_k + j dt) - p_j|^2 + r sum_i |a_i|^2 + s sum_i |(a_i - a_(i-1)) / dt|^2
# with a the tip acceleration of the computed-torque double integrator. Peak torque limits are
# hard constraints. Common parameters (control_rate, lockstep, ...) and phantom.* come from the
# runner / config/phantom.yaml.
mpc_controller:
  ros__parameters:
    mode: tuned                     # tuned | paper
    buffer_s: 4.0                   # heart history kept [s]
    min_period_s: 0.25              # heart periods accepted from /heart/frequencies w_c [s]
    max_period_s: 2.0
    max_sample_jump: 0.01           # [m] a sample this far from the latest one is skipped as an outlier (a second in a row is kept; 0 = off)
    torque_limits: [1.72, 1.44, 1.44]   # constraint |tau_i| <= limit [N m] (the peak limits)
    solver_max_iterations: 100
    # Paper mode: the GPC form of the source paper's reference [6] (error + input-increment
    # penalty), plain previous-cycle predictor with respiratory offset correction. The paper
    # gives no weights or horizon for its MPC; these are ours.
    paper:
      horizon_s: 0.04               # [s]
      control_horizon_steps: 0      # free moves (0 = whole horizon)
      tracking_weight: 1.0          # q [1/m^2]
      acceleration_weight: 0.0      # r [s^4/m^2]
      jerk_weight: 1.5e-15          # s [s^6/m^2] (jerk: rate-independent Delta-u penalty)
      offset_correction: true
      offset_samples: 1
      history_smoothing_s: 0.0     # [s] no smoothing of the past cycle
    # Tuned mode: acceleration (effort) penalty, 35 ms centred smoothing of the past cycle (9 samples
    # at 257 Hz; none at 25 Hz, where one sample is 40 ms);
    # chosen by benchmarks/bench_mpc_controller.py --sweep as the point that beats paper mode on
    # both RMS error and dynamic-torque RMS (the horizon beyond ~40 ms changes nothing).
    tuned:
      horizon_s: 0.05
      control_horizon_steps: 0
      tracking_weight: 1.0
      acceleration_weight: 3.0e-10
      jerk_weight: 0.0
      offset_correction: true
      offset_samples: 1
      history_smoothing_s: 0.035   # [s] centred moving average of the past cycle: 2 floor(0.035 fs / 2) + 1 samples
