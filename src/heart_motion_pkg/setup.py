from glob import glob
import os

from setuptools import find_packages, setup

PACKAGE = 'heart_motion_pkg'


def _bag_data_files():
    """The workspace's bags/ (heart bags, their README, sources and licences) into share/<pkg>/bags,
    one entry per directory, so `get_package_share_directory('heart_motion_pkg')` finds them."""
    root = os.path.join('..', '..', 'bags')
    entries = []
    for directory in sorted(
        {os.path.dirname(p) for p in glob(os.path.join(root, '**', '*'), recursive=True)}
    ):
        files = sorted(p for p in glob(os.path.join(directory, '*')) if os.path.isfile(p))
        if files:
            relative = os.path.relpath(directory, root)
            target = os.path.join('share', PACKAGE, 'bags', '' if relative == '.' else relative)
            entries.append((os.path.normpath(target), files))
    return entries


setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        (os.path.join('share', PACKAGE), ['package.xml']),
        *_bag_data_files(),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Heart tracking team',
    maintainer_email='heart-tracking@example.org',
    description='Heart point-of-interest motion: coupled dual Fourier model (eq. 2), synthesizer, bag replay source node and the once-per-cycle frequency estimator (eq. 5).',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'heart_source = heart_motion_pkg.heart_source:main',
            'frequency_estimator = heart_motion_pkg.frequency_estimator:main',
            'heart_bag_tool = heart_motion_pkg.heart_bag_tool:main',
        ],
    },
)
