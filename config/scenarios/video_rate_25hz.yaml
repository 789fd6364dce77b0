# Video-rate sensor: a human heart at 80 beats/min (w_c = 8.378 rad/s) and 12 breaths/min
# (w_r = 1.257 rad/s) seen by a 25 Hz camera tracker (Nyquist 78.5 rad/s), 20 s. Heart-rate
# variability 3 %, sharp systole (0.25), breath variation 8 % (period) and 10 % (depth), 0.1 mm
# white noise and 0.5 mm outliers (0.4 % of the frames). Amplitudes [x, y, z] in metres per
# harmonic. Bag: bags/video_rate_25hz.
scenario:
  name: video_rate_25hz
  description: Human, 80 bpm / 12 breaths/min, HRV 3 %, sharp systole, 25 Hz video-rate tracker, 20 s.
  duration_s: 20.0
  sample_rate_hz: 25.0
  noise_std_m: 1.0e-4
  seed: 20260705
  respiratory:
    rate_rad_s: 1.257
    period_variability: 0.08
    depth_variability: 0.10
    variability_correlation: 0.3
    amplitudes_m:
      - [1.8e-3, 4.5e-3, 2.8e-3]
      - [5.0e-4, 1.2e-3, 8.0e-4]
      - [1.5e-4, 3.5e-4, 2.5e-4]
  cardiac:
    rate_rad_s: 8.378
    period_variability: 0.03
    variability_correlation: 0.5
    sharpness: 0.25
    amplitudes_m:
      - [1.0e-3, 1.8e-3, 1.3e-3]
      - [5.0e-4, 9.0e-4, 6.5e-4]
      - [2.5e-4, 4.5e-4, 3.2e-4]
      - [1.2e-4, 2.2e-4, 1.6e-4]
      - [6.0e-5, 1.1e-4, 8.0e-5]
  coupled:
    minus_amplitudes_m:
      - [1.5e-4, 2.5e-4, 2.0e-4]
    plus_amplitudes_m:
      - [1.3e-4, 2.2e-4, 1.8e-4]
  outliers:
    fraction: 0.004
    magnitude_m: 5.0e-4
