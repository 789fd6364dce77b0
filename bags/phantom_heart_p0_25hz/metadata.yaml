rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    heart.centring: 'mean: subtracted the mean position [5.4530, -9.5069, 52.4927]
      mm as the rest position (requested)'
    heart.description: "Recorded beating-heart phantom (real data, no truth), point
      0 of 4 of measuresPhantom.mat from zwr-04/ST-LSTM (Zhang et al., IEEE SPL 29
      (2022) 787-791), MIT licence: bags/LICENSES/phantom_heart_MIT.txt. Point 0 has
      the largest motion of the four (RMS 3-D displacement about its mean 1.66 mm;
      points 1-3: 1.06, 1.39, 1.51 mm; 3-D peak-to-peak 7.5 mm). The rate is not stated
      with the data: 25 Hz is an assumption (video rate, as in the data's README:
      period 0.667 s, 9.42 rad/s, 90 bpm); at 30 Hz the same samples would mean 11.3
      rad/s. Cardiac motion only, no breathing. Centred on its mean position (rest_offset_m,
      camera frame, taken as base_link)."
    heart.layout: "variable 'measures' (12, 750): time along the columns (750 samples,
      one per column), 4 point(s) x (x, y, z) along the rows: the 12 rows are 3 coordinates
      x 4 point(s) (750 is a multiple of 3 too, but longer: time)"
    heart.original_file: measuresPhantom.mat
    heart.point: '0'
    heart.points_in_file: '4'
    heart.provenance: heart_bag_tool import measuresPhantom.mat --variable 
      measures --point 0 --rate 25.0 --units mm --centre mean
    heart.rest_offset_m: '[0.005452997885008415, -0.009506898370462301, 0.0524926710769282]'
    heart.sample_rate_hz: '25.0'
    heart.source: imported
    heart.units: mm
  duration:
    nanoseconds: 29960000000
  files:
  - duration:
      nanoseconds: 29960000000
    message_count: 750
    path: phantom_heart_p0_25hz.mcap
    starting_time:
      nanoseconds_since_epoch: 0
  message_count: 750
  relative_file_paths:
  - phantom_heart_p0_25hz.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 0
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 750
    topic_metadata:
      name: /heart/poi
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/PointStamped
      type_description_hash: 
        RIHS01_4c0296af86e01e562e9e0405d138a01537247580076c58ea38d7923ac1045897
  version: 9
