# Anaesthetised, ventilated pig: 115 beats/min (w_c = 12.043 rad/s), ventilator at 16 breaths/min
# (w_r = 1.676 rad/s, exactly regular: no breath-to-breath variation), 60 Hz, 20 s. Low heart-rate
# variability (1.5 %, strongly correlated), a sharp systole (0.3), 0.1 mm white noise.
# Amplitudes [x, y, z] in metres per harmonic. Bag: bags/pig_ventilated.
scenario:
  name: pig_ventilated
  description: Ventilated pig, 115 bpm / 16 breaths/min (ventilator), HRV 1.5 %, sharp systole, 60 Hz, 20 s.
  duration_s: 20.0
  sample_rate_hz: 60.0
  noise_std_m: 1.0e-4
  seed: 20260702
  respiratory:
    rate_rad_s: 1.676
    amplitudes_m:
      - [1.5e-3, 4.0e-3, 2.5e-3]
      - [4.5e-4, 1.2e-3, 8.0e-4]
      - [1.5e-4, 4.0e-4, 2.5e-4]
      - [5.0e-5, 1.5e-4, 1.0e-4]
  cardiac:
    rate_rad_s: 12.043
    drift_amplitude_rad_s: 0.1
    drift_period_s: 40.0
    drift_phase_rad: 1.0
    period_variability: 0.015
    variability_correlation: 0.7
    sharpness: 0.3
    amplitudes_m:
      - [1.2e-3, 2.0e-3, 1.5e-3]
      - [6.0e-4, 1.0e-3, 7.5e-4]
      - [3.0e-4, 5.0e-4, 3.8e-4]
      - [1.7e-4, 2.8e-4, 2.1e-4]
      - [9.0e-5, 1.5e-4, 1.1e-4]
      - [5.0e-5, 8.0e-5, 6.0e-5]
      - [2.7e-5, 4.5e-5, 3.4e-5]
      - [1.5e-5, 2.5e-5, 1.9e-5]
  coupled:
    minus_amplitudes_m:
      - [2.0e-4, 3.5e-4, 2.6e-4]
      - [1.0e-4, 1.8e-4, 1.3e-4]
    plus_amplitudes_m:
      - [1.8e-4, 3.0e-4, 2.2e-4]
      - [9.0e-5, 1.5e-4, 1.1e-4]
