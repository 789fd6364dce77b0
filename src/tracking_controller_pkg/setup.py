import os

from setuptools import find_packages, setup

PACKAGE = 'tracking_controller_pkg'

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
    description='Controller interface of the PHANToM: TrackingController protocol, controller node base, lockstep loop and test harness, computed-torque PD baseline.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'computed_torque_pd = tracking_controller_pkg.computed_torque_pd:main',
        ],
    },
)
