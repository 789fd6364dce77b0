# computed_torque_pd: computed-torque PD on the latest measured POI, the baseline without a heart
# model (src/tracking_controller_pkg/README.md). Common parameters (control_rate, lockstep, ...)
# and phantom.* come from the runner / config/phantom.yaml.
computed_torque_pd:
  ros__parameters:
    feedback_natural_frequency: 150.0  # omega_n of K_p = omega_n^2 [rad/s] (joint space, through M(theta))
    feedback_damping_ratio: 1.0        # zeta of K_d = 2 zeta omega_n
    tracker_bandwidth: 150.0           # omega_f: both poles of the alpha-beta POI tracker [rad/s]
    velocity_feedforward: true         # feed J^-1 v_hat forward
    max_extrapolation: 0.02            # longest extrapolation past the latest sample [s]
    max_sample_jump: 0.01              # [m] a sample this far from the tracked POI is skipped as an outlier (a second in a row is kept; 0 = off)
