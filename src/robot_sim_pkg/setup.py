import os

from setuptools import find_packages, setup

PACKAGE = 'robot_sim_pkg'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        (os.path.join('share', PACKAGE), ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Heart tracking team',
    maintainer_email='heart-tracking@example.org',
    description='PHANToM 1.5 model (eq. 6, Tables 1-2): kinematics, dynamics, fixed-step integrator, and the lockstep dynamics simulator node.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'robot_sim = robot_sim_pkg.robot_sim:main',
        ],
    },
)
