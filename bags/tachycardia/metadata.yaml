rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    heart.description: Tachycardia, 160 bpm / 20 breaths/min, HRV 1 %, one 
      ectopic beat, 500 Hz, 10 s.
    heart.duration_s: '10.0'
    heart.provenance: heart_bag_tool generate tachycardia.yaml
    heart.sample_rate_hz: '500.0'
    heart.scenario: tachycardia
    heart.seed: '20260703'
    heart.source: synthesized
  duration:
    nanoseconds: 10000000000
  files:
  - duration:
      nanoseconds: 10000000000
    message_count: 15003
    path: tachycardia.mcap
    starting_time:
      nanoseconds_since_epoch: 0
  message_count: 15003
  relative_file_paths:
  - tachycardia.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 0
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 5001
    topic_metadata:
      name: /heart/poi
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/PointStamped
      type_description_hash: 
        RIHS01_4c0296af86e01e562e9e0405d138a01537247580076c58ea38d7923ac1045897
  - message_count: 5001
    topic_metadata:
      name: /heart/poi_truth
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/PointStamped
      type_description_hash: 
        RIHS01_4c0296af86e01e562e9e0405d138a01537247580076c58ea38d7923ac1045897
  - message_count: 5001
    topic_metadata:
      name: /heart/frequencies_truth
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/Vector3Stamped
      type_description_hash: 
        RIHS01_d4829622288cbb443886e7ea94ea5671a3b1be6bab4ad04224432a65f7d7887a
  version: 9
