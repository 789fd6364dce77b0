# Human at rest: 70 beats/min (w_c = 7.330 rad/s), 14 breaths/min (w_r = 1.466 rad/s), 100 Hz, 20 s.
# Real-heart features: heart-rate variability 4 % (correlated beat to beat) on a slow drift, a sharp
# systole (phase warp 0.35), one ectopic beat near t = 11 s (65 % of a beat, then a compensatory
# pause), breath-to-breath variation of period (8 %) and depth (10 %), a slightly skewed breath,
# 0.05 mm white noise and 1 mm tracking outliers on 0.2 % of the samples. Amplitudes [x, y, z] in metres per harmonic.
# Bag: bags/human_rest.
scenario:
  name: human_rest
  description: Human at rest, 70 bpm / 14 breaths/min, HRV 4 %, sharp systole, one ectopic beat, 100 Hz, 20 s.
  duration_s: 20.0
  sample_rate_hz: 100.0
  noise_std_m: 5.0e-5
  seed: 20260701
  respiratory:
    rate_rad_s: 1.466
    drift_amplitude_rad_s: 0.05
    drift_period_s: 50.0
    period_variability: 0.08
    depth_variability: 0.10
    variability_correlation: 0.3
    sharpness: 0.2
    amplitudes_m:
      - [1.8e-3, 4.5e-3, 2.8e-3]
      - [5.0e-4, 1.2e-3, 8.0e-4]
      - [1.5e-4, 3.5e-4, 2.5e-4]
      - [5.0e-5, 1.2e-4, 8.0e-5]
  cardiac:
    rate_rad_s: 7.330
    drift_amplitude_rad_s: 0.15
    drift_period_s: 25.0
    drift_phase_rad: 0.7
    period_variability: 0.04
    variability_correlation: 0.5
    sharpness: 0.35
    premature_at_s: [11.0]
    prematurity: 0.65
    amplitudes_m:
      - [1.0e-3, 1.8e-3, 1.3e-3]
      - [6.0e-4, 1.0e-3, 7.0e-4]
      - [3.0e-4, 5.0e-4, 3.5e-4]
      - [1.6e-4, 2.6e-4, 1.9e-4]
      - [8.0e-5, 1.3e-4, 1.0e-4]
      - [4.0e-5, 7.0e-5, 5.0e-5]
      - [2.0e-5, 3.5e-5, 2.5e-5]
      - [1.0e-5, 1.8e-5, 1.3e-5]
  coupled:
    minus_amplitudes_m:
      - [1.5e-4, 2.5e-4, 2.0e-4]
      - [6.0e-5, 1.0e-4, 8.0e-5]
    plus_amplitudes_m:
      - [1.3e-4, 2.2e-4, 1.8e-4]
      - [5.0e-5, 9.0e-5, 7.0e-5]
  outliers:
    fraction: 0.002
    magnitude_m: 1.0e-3
