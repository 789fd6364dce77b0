"""Topic names and QoS profiles of the graph (docs/architecture.md, "Topics")."""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

CLOCK = '/clock'
HEART_POI = '/heart/poi'
HEART_POI_TRUTH = '/heart/poi_truth'
HEART_FREQUENCIES_TRUTH = '/heart/frequencies_truth'
HEART_END_OF_DATA = '/heart/end_of_data'
HEART_FREQUENCIES = '/heart/frequencies'
JOINT_STATES = '/joint_states'
ROBOT_TIP = '/robot/tip'
EFFORT_COMMANDS = '/effort_controller/commands'
TRACKING_ERROR = '/tracking/error'
#: robot_sim's safety supervisor state (diagnostic_msgs/DiagnosticArray, status 'safety_supervisor').
DIAGNOSTICS = '/diagnostics'
#: std_srvs/srv/Trigger: reset a latched safety supervisor (robot_sim).
SAFETY_RESET = '/safety/reset'

JOINT_NAMES = ('joint1', 'joint2', 'joint3')
BASE_FRAME = 'base_link'

#: Lockstep streams: nothing may be dropped, nothing is kept for late joiners.
STREAM_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_ALL,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
#: Wall clock, a controller's /joint_states: only the newest state counts. A controller that fell
#: behind (a slow step, a start-up backlog) skips to the newest instead of answering states tens of
#: ms old (after a start-up backlog it answered states 70-88 ms old for 0.5 s, and the tip went
#: 6 mm off the heart); the usual ROS practice for a control loop's input: KEEP_LAST 1.
LATEST_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
#: Once-per-cycle estimates: latched so a late controller or recorder still gets them.
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
#: End-of-data marker: one latched message.
MARKER_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

#: QoS per topic, for the recorder and inspection tools.
TOPIC_QOS = {
    CLOCK: STREAM_QOS,
    HEART_POI: STREAM_QOS,
    HEART_POI_TRUTH: STREAM_QOS,
    HEART_FREQUENCIES_TRUTH: STREAM_QOS,
    HEART_END_OF_DATA: MARKER_QOS,
    HEART_FREQUENCIES: LATCHED_QOS,
    JOINT_STATES: STREAM_QOS,
    ROBOT_TIP: STREAM_QOS,
    EFFORT_COMMANDS: STREAM_QOS,
    TRACKING_ERROR: STREAM_QOS,
    DIAGNOSTICS: STREAM_QOS,
}

#: ROS type names per topic (rosbag2 / rosbags spelling).
TOPIC_TYPES = {
    CLOCK: 'rosgraph_msgs/msg/Clock',
    HEART_POI: 'geometry_msgs/msg/PointStamped',
    HEART_POI_TRUTH: 'geometry_msgs/msg/PointStamped',
    HEART_FREQUENCIES_TRUTH: 'geometry_msgs/msg/Vector3Stamped',
    HEART_END_OF_DATA: 'std_msgs/msg/Header',
    HEART_FREQUENCIES: 'diagnostic_msgs/msg/DiagnosticArray',
    JOINT_STATES: 'sensor_msgs/msg/JointState',
    ROBOT_TIP: 'geometry_msgs/msg/PointStamped',
    EFFORT_COMMANDS: 'std_msgs/msg/Float64MultiArray',
    TRACKING_ERROR: 'geometry_msgs/msg/Vector3Stamped',
    DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray',
}
