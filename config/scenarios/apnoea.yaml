# Apnoea (ventilator pause): a ventilated heart at 100 beats/min (w_c = 10.472 rad/s) and 18
# breaths/min (w_r = 1.885 rad/s); the ventilator is paused at t = 5 s: the breath in progress is
# finished, then no breathing for the rest of the recording (w_r = 0 on /heart/frequencies_truth).
# Sensor at 30 Hz, 20 s. Heart-rate variability 2 %, sharp systole (0.3), 0.1 mm white noise.
# Amplitudes [x, y, z] in metres per harmonic. Bag: bags/apnoea.
scenario:
  name: apnoea
  description: Ventilator paused at 5 s (apnoea to the end), 100 bpm / 18 breaths/min before, HRV 2 %, 30 Hz, 20 s.
  duration_s: 20.0
  sample_rate_hz: 30.0
  noise_std_m: 1.0e-4
  seed: 20260704
  respiratory:
    rate_rad_s: 1.885
    pauses_s: [[5.0, 25.0]]
    amplitudes_m:
      - [1.5e-3, 4.0e-3, 2.5e-3]
      - [4.5e-4, 1.2e-3, 8.0e-4]
      - [1.5e-4, 4.0e-4, 2.5e-4]
  cardiac:
    rate_rad_s: 10.472
    period_variability: 0.02
    variability_correlation: 0.5
    sharpness: 0.3
    amplitudes_m:
      - [1.2e-3, 2.0e-3, 1.5e-3]
      - [6.0e-4, 1.0e-3, 7.5e-4]
      - [3.0e-4, 5.0e-4, 3.8e-4]
      - [1.5e-4, 2.5e-4, 1.9e-4]
      - [7.5e-5, 1.2e-4, 9.0e-5]
      - [3.7e-5, 6.0e-5, 4.5e-5]
  coupled:
    minus_amplitudes_m:
      - [2.0e-4, 3.5e-4, 2.6e-4]
      - [1.0e-4, 1.8e-4, 1.3e-4]
    plus_amplitudes_m:
      - [1.8e-4, 3.0e-4, 2.2e-4]
      - [9.0e-5, 1.5e-4, 1.1e-4]
