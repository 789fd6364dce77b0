# Short heart (same heart as benchmark_heart, first 8 s): the paper's pig-heart rates (w_r = 2.146, w_c = 12.591 rad/s, section IV.A),
# sampled at 257 Hz like the Case Western data, 8 s (fast tests). More harmonics than any fitted model
# (5 respiratory, 10 cardiac, 4 coupled pairs), slow sinusoidal drift of both rates (integrated
# phase), 0.1 mm white noise. Amplitudes [x, y, z] in metres per harmonic. Bag: bags/short_heart.
scenario:
  name: short_heart
  description: Synthetic POI motion at the paper's rates (2.146 / 12.591 rad/s), 257 Hz, 8 s (fast tests).
  duration_s: 8.0
  sample_rate_hz: 257.0
  noise_std_m: 1.0e-4
  seed: 20260611
  respiratory:
    rate_rad_s: 2.146
    drift_amplitude_rad_s: 0.06
    drift_period_s: 45.0
    drift_phase_rad: 0.5
    amplitudes_m:
      - [1.5e-3, 4.0e-3, 2.5e-3]
      - [4.5e-4, 1.2e-3, 8.0e-4]
      - [1.5e-4, 4.0e-4, 2.5e-4]
      - [5.0e-5, 1.5e-4, 1.0e-4]
      - [2.0e-5, 6.0e-5, 4.0e-5]
  cardiac:
    rate_rad_s: 12.591
    drift_amplitude_rad_s: 0.04
    drift_period_s: 40.0
    drift_phase_rad: 1.3
    amplitudes_m:
      - [1.2e-3, 2.0e-3, 1.5e-3]
      - [6.0e-4, 1.0e-3, 7.5e-4]
      - [3.0e-4, 5.0e-4, 3.8e-4]
      - [1.7e-4, 2.8e-4, 2.1e-4]
      - [9.0e-5, 1.5e-4, 1.1e-4]
      - [5.0e-5, 8.0e-5, 6.0e-5]
      - [2.7e-5, 4.5e-5, 3.4e-5]
      - [1.5e-5, 2.5e-5, 1.9e-5]
      - [8.0e-6, 1.4e-5, 1.0e-5]
      - [5.0e-6, 8.0e-6, 6.0e-6]
  coupled:
    minus_amplitudes_m:
      - [2.0e-4, 3.5e-4, 2.6e-4]
      - [1.0e-4, 1.8e-4, 1.3e-4]
      - [5.0e-5, 8.0e-5, 6.0e-5]
      - [2.0e-5, 3.0e-5, 2.5e-5]
    plus_amplitudes_m:
      - [1.8e-4, 3.0e-4, 2.2e-4]
      - [9.0e-5, 1.5e-4, 1.1e-4]
      - [4.0e-5, 7.0e-5, 5.0e-5]
      - [2.0e-5, 3.0e-5, 2.5e-5]
