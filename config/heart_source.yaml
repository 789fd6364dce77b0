# heart_source: replays a heart bag (bag_path) or synthesizes a scenario (scenario_path) onto
# /heart/poi (+ truth). Set at most one of bag_path / scenario_path; neither = the bundled
# benchmark bag. A relative bag_path is the working directory's, else the bundled bag of that
# name (share/heart_motion_pkg/bags/<name>); the runner and the launch files pass absolute ones.
heart_source:
  ros__parameters:
    bag_path: ''                      # '' = share/heart_motion_pkg/bags/benchmark_heart
    scenario_path: ''
    rest_position: [0.0, 0.0, 0.0]   # POI rest position in base_link [m]
    lockstep: true                    # driven by /clock; false = wall clock at the recorded pace
    min_poi_subscribers: 1            # wait for this many /heart/poi subscribers before publishing
    min_truth_subscribers: 0          # and this many subscribers on each truth topic (when the data has the truth)
    min_end_subscribers: 0            # when stopped, first wait (5 s at most) for this many /heart/end_of_data subscribers
    gate_poll_period: 0.01            # [s]
    stats_file: ''
