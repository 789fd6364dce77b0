from glob import glob
import os

from setuptools import find_packages, setup

PACKAGE = 'heart_tracking_bringup'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        (os.path.join('share', PACKAGE), ['package.xml']),
        (os.path.join('share', PACKAGE, 'launch'), glob('launch/*.launch.py')),
        # The workspace-level config/ (presets, node parameters, scenarios) ships with the bringup package.
        (os.path.join('share', PACKAGE, 'config'), glob('../../config/*.yaml')),
        (os.path.join('share', PACKAGE, 'config', 'experiments'), glob('../../config/experiments/*.yaml')),
        (os.path.join('share', PACKAGE, 'config', 'scenarios'), glob('../../config/scenarios/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Heart tracking team',
    maintainer_email='heart-tracking@example.org',
    description='Experiments: node-graph runner, MCAP recorder, command-line tool, controller comparison, report and launch files.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'cardiac = heart_tracking_bringup.cardiac:main',
            'bag_recorder = heart_tracking_bringup.bag_recorder:main',
            'bag_player = heart_tracking_bringup.bag_player:main',
            'estimate_fault_injector = heart_tracking_bringup.estimate_fault_injector:main',
            'fault_relay = heart_tracking_bringup.fault_relay:main',
        ],
    },
)
