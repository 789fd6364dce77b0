rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    heart.description: Human, 80 bpm / 12 breaths/min, HRV 3 %, sharp systole, 
      25 Hz video-rate tracker, 20 s.
    heart.duration_s: '20.0'
    heart.provenance: heart_bag_tool generate video_rate_25hz.yaml
    heart.sample_rate_hz: '25.0'
    heart.scenario: video_rate_25hz
    heart.seed: '20260705'
    heart.source: synthesized
  duration:
    nanoseconds: 20000000000
  files:
  - duration:
      nanoseconds: 20000000000
    message_count: 1503
    path: video_rate_25hz.mcap
    starting_time:
      nanoseconds_since_epoch: 0
  message_count: 1503
  relative_file_paths:
  - video_rate_25hz.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 0
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 501
    topic_metadata:
      name: /heart/poi
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/PointStamped
      type_description_hash: 
        RIHS01_4c0296af86e01e562e9e0405d138a01537247580076c58ea38d7923ac1045897
  - message_count: 501
    topic_metadata:
      name: /heart/poi_truth
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/PointStamped
      type_description_hash: 
        RIHS01_4c0296af86e01e562e9e0405d138a01537247580076c58ea38d7923ac1045897
  - message_count: 501
    topic_metadata:
      name: /heart/frequencies_truth
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/Vector3Stamped
      type_description_hash: 
        RIHS01_d4829622288cbb443886e7ea94ea5671a3b1be6bab4ad04224432a65f7d7887a
  version: 9
