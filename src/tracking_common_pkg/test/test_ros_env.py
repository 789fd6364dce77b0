"""Domain leases are exclusive; the environment keeps DDS on loopback."""

from tracking_common_pkg.ros_env import lease_domain_id, loopback_env, ros_args


def test_leases_are_exclusive_until_released():
    a = lease_domain_id(start=5)
    b = lease_domain_id(start=5)
    try:
        assert a.domain_id != b.domain_id
    finally:
        a.release()
        b.release()


def test_loopback_env_forces_localhost_with_a_domain():
    env = loopback_env(42, '/tmp/x', base={'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'PATH': '/bin'})
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert env['ROS_DOMAIN_ID'] == '42' and env['ROS_LOG_DIR'] == '/tmp/x'
    kept = loopback_env(None, base={'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'ROS_DOMAIN_ID': '3'})
    assert kept['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET' and kept['ROS_DOMAIN_ID'] == '3'


def test_ros_args_render_parameters():
    args = ros_args('n', {'a': 1.0, 'b': True, 'c': [0.0, 1.5], 'd': '', 'e': 'x y'}, ['p.yaml'])
    assert args == [
        '--ros-args',
        '-r',
        '__node:=n',
        '--params-file',
        'p.yaml',
        '-p',
        'a:=1.0',
        '-p',
        'b:=true',
        '-p',
        'c:=[0.0,1.5]',
        '-p',
        "d:=''",
        '-p',
        "e:='x y'",
    ]
