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
