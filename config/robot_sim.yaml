# robot_sim: the simulated PHANToM 1.5 (docs/architecture.md, "Time"). Give config/phantom.yaml too.
#
# Set per run by the runner / launch file (on the command line), so NOT set here -- a node-keyed
# entry in this file would win over `-p` when config/phantom.yaml (key /**) is listed first:
#   lockstep: true                    # deterministic lockstep (publishes /clock) or wall clock
#   control_rate: 1000.0              # [Hz]; 257.0 works too
#   duration: 0.0                     # [s] simulated; K = round(duration * control_rate); 0 = forever
#   min_joint_state_subscribers: 1    # lockstep start-up: matched subscriptions to wait for
#   min_clock_subscribers: 0
#   min_tip_subscribers: 0
#   min_diagnostics_subscribers: 0    # matched /diagnostics subscriptions (the recorder)
#   min_command_publishers: 1         # matched publishers on /effort_controller/commands
#   stats_file: ''                    # JSON counters written at the end when set
robot_sim:
  ros__parameters:
    substeps: 2                       # RK4 substeps per control period
    saturate_at_peak: true            # clip torques at phantom.torque_peak [N m]
    initial_position: [0.0, 0.0, 0.0] # [rad] operating point (home pose, p = 0, cond J = 1.26)
    initial_velocity: [0.0, 0.0, 0.0] # [rad/s]
    stall_timeout: 10.0               # [s wall] lockstep: no awaited command for this long -> exit 3
    startup_timeout: 60.0             # [s wall] lockstep: graph not ready for this long -> exit 3; 0 = wait forever
    command_timeout: 0.05             # [s wall] wall clock: stale-command watchdog
    watchdog_damping: 0.05            # [N m s/rad] wall clock: damping of the gravity-compensated hold
    safety:                           # the safety supervisor on the command path (docs/architecture.md "Safety supervisor")
      enabled: true                   # false only for robot_sim tests without a heart source
      envelope: 0.003                 # [m] largest tip distance from the latest measured /heart/poi sample
      acquisition_time: 1.0           # [s] start-up: acquisition_envelope (or initial distance + 1 mm) applies
      acquisition_envelope: 0.006     # [m]
      workspace_min: [-0.03, -0.03, -0.03]  # [m] workspace box, base frame (the POI rest position is the origin)
      workspace_max: [0.03, 0.03, 0.03]     # [m]
      max_tip_speed: 1.0              # [m/s]
      max_tip_acceleration: 300.0     # [m/s^2] under the commanded torque
      max_joint_velocity: [5.0, 5.0, 5.0]  # [rad/s]
      heart_timeout: 0.2              # [s] no valid /heart/poi sample for this long: heart_data_stopped
      heart_max_speed: 0.15           # [m/s] envelope + this x age of the latest valid sample; outlier bound (bags' max 0.1225 + 20 %)
      outlier_gate: 0.002             # [m] noise allowed on top of heart_max_speed between two valid samples
      heart_clock_tolerance: 0.02     # [s] wall clock: a sample stamped this far after its arrival is not valid
      command_timeout: 0.05           # [s wall] wall clock: stale command
      resumption: latched             # latched (until /safety/reset) | automatic
      max_resumptions: 3              # automatic: resumptions before the next safe state latches
      healthy_time: 0.5               # [s] passing commands before resuming / accepting a reset
      safe_natural_frequency: 100.0   # [rad/s] safe law: Cartesian spring to the latest POI
      safe_damping_ratio: 1.0
      safe_max_acceleration: 100.0    # [m/s^2] safe law's largest commanded tip acceleration
      braking_deceleration: 50.0      # [m/s^2] envelope check: braking the safe law is assumed to achieve
      max_torque_rate: 500.0          # [N m/s] torque change limit in and out of the safe state (0.5 N m per 1 kHz step)
      diagnostics_period: 0.1         # [s step time] /diagnostics period (and on every state change)
