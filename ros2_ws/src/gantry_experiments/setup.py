"""Install the gantry_experiments ament_python package."""

import os
from glob import glob

from setuptools import find_packages, setup

package_name = 'gantry_experiments'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages',
            ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', [p for p in glob('config/*') if os.path.isfile(p)]),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='GIST-ILC maintainers',
    maintainer_email='maintainers@users.noreply.gistilcon.example',
    description='Tools: gantry-experiment, its supervisor, studies, tuning, live view, bags.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'gantry-experiment = gantry_experiments.cli.experiment:main',
            'gantry-bag = gantry_experiments.cli.bag:main',
            'gantry-report = gantry_experiments.cli.report:main',
            'gantry-compare = gantry_experiments.cli.compare:main',
            'gantry-sweep = gantry_experiments.cli.sweep:main',
            'gantry-tune = gantry_experiments.cli.tune:main',
            'gantry-params = gantry_experiments.cli.params:main',
            'gantry-identify = gantry_experiments.cli.identify:main',
            'live = gantry_experiments.cli.live:main',
        ],
    },
)
