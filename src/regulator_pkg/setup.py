import os

from setuptools import find_packages, setup

PACKAGE = 'regulator_pkg'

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
    description='Output regulator for heart motion tracking: internal model (eqs. 16-41), observer (eq. 43) and control law (eq. 42).',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'output_regulator = regulator_pkg.output_regulator:main',
        ],
    },
)
