# Tachycardia: 160 beats/min (w_c = 16.755 rad/s), 20 breaths/min (w_r = 2.094 rad/s), sensor at
# 500 Hz, 10 s. Little heart-rate variability (1 %), a sharp systole (0.3), one ectopic beat near
# t = 4.5 s (70 % of a beat, compensatory pause), breath variation 5 % (period and depth),
# 0.05 mm white noise and 0.8 mm outliers on 0.1 % of the samples. Amplitudes [x, y, z] in metres per harmonic.
# Bag: bags/tachycardia.
scenario:
  name: tachycardia
  description: Tachycardia, 160 bpm / 20 breaths/min, HRV 1 %, one ectopic beat, 500 Hz, 10 s.
  duration_s: 10.0
  sample_rate_hz: 500.0
  noise_std_m: 5.0e-5
  seed: 20260703
  respiratory:
    rate_rad_s: 2.094
    period_variability: 0.05
    depth_variability: 0.05
    amplitudes_m:
      - [1.5e-3, 3.5e-3, 2.2e-3]
      - [4.0e-4, 1.0e-3, 6.5e-4]
      - [1.2e-4, 3.0e-4, 2.0e-4]
  cardiac:
    rate_rad_s: 16.755
    drift_amplitude_rad_s: 0.2
    drift_period_s: 30.0
    period_variability: 0.01
    variability_correlation: 0.5
    sharpness: 0.3
    premature_at_s: [4.5]
    prematurity: 0.7
    amplitudes_m:
      - [9.0e-4, 1.5e-3, 1.1e-3]
      - [4.5e-4, 7.5e-4, 5.5e-4]
      - [2.2e-4, 3.7e-4, 2.8e-4]
      - [1.1e-4, 1.9e-4, 1.4e-4]
      - [5.5e-5, 9.0e-5, 7.0e-5]
      - [2.8e-5, 4.5e-5, 3.5e-5]
      - [1.4e-5, 2.3e-5, 1.7e-5]
      - [7.0e-6, 1.2e-5, 9.0e-6]
      - [3.5e-6, 6.0e-6, 4.5e-6]
      - [2.0e-6, 3.0e-6, 2.2e-6]
  coupled:
    minus_amplitudes_m:
      - [1.5e-4, 2.5e-4, 1.9e-4]
      - [7.0e-5, 1.2e-4, 9.0e-5]
    plus_amplitudes_m:
      - [1.3e-4, 2.2e-4, 1.7e-4]
      - [6.0e-5, 1.0e-4, 8.0e-5]
  outliers:
    fraction: 0.001
    magnitude_m: 8.0e-4
