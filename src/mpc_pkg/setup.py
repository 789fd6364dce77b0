import os

from setuptools import find_packages, setup

PACKAGE = 'mpc_pkg'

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
    description='Receding-horizon model predictive control baseline with previous-cycle heart motion prediction (Bebek & Cavusoglu).',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'mpc_controller = mpc_pkg.mpc_controller:main',
        ],
    },
)
