# `cardiac sweep --sweep seed_sweep`: synthesized hearts, several seeds of each scenario (noise,
# heart-rate variability and the other random draws of config/scenarios/<name>.yaml change with
# the seed), x every controller, 10 s each: 2 scenarios x 3 seeds x 3 controllers = 18 cases.
# heart_source synthesizes each seeded scenario (parameter scenario_path) instead of replaying a
# bag; the seeded files are written to ~/.cache/cardiac/scenarios ($CARDIAC_SCENARIO_DIR).
experiment:
  bag: 'bags/short_heart'       # required by every preset; scenario cases do not replay it
  controllers: ['output_regulator', 'mpc_controller', 'computed_torque_pd']
  duration: 10.0                # scenario cases need a positive duration [s]
  control_rate: 1000.0
  transient_s: 2.0
  parameters: {}
sweep:
  scenarios:
    - 'config/scenarios/human_rest.yaml'
    - 'config/scenarios/pig_ventilated.yaml'
  seeds: [1, 2, 3]
  controllers: ['output_regulator', 'mpc_controller', 'computed_torque_pd']
