"""Temporary coordination note for the engineers building the controllers (removed at integration).

The controller node base moved to ``robot_sim_pkg.tracking_controller_node.TrackingControllerNode``
(it needs the robot model, and tracking_common_pkg must not depend on robot_sim_pkg).
Use ``tracking_common_pkg.node_main.run_node(YourNode)`` in ``main()``.
"""

raise ImportError(
    'TrackingControllerNode lives in robot_sim_pkg.tracking_controller_node; '
    'main() helper: tracking_common_pkg.node_main.run_node')
