# heart_source: replays a heart bag (bag_path) or synthesizes a scenario (scenario_path) onto
# /heart/poi (+ truth). Set exactly one of bag_path / scenario_path (paths relative to the
# working directory; the runner passes absolute ones).
heart_source:
  ros__parameters:
    bag_path: 'bags/benchmark_heart'
    scenario_path: ''
    rest_position: [0.0, 0.0, 0.0]   # POI rest position in base_link [m]
    lockstep: true                    # driven by /clock; false = wall clock at the recorded pace
    min_poi_subscribers: 1            # wait for this many /heart/poi subscribers before publishing
    min_truth_subscribers: 0          # and this many subscribers on each truth topic (when the data has the truth)
    gate_poll_period: 0.01            # [s]
    stats_file: ''
