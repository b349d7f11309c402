"""Install the ilc_core ament_python package."""

import os
from glob import glob

from setuptools import find_packages, setup

package_name = 'ilc_core'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages',
            ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', [p for p in glob('config/*') if os.path.isfile(p)]),
        ('share/' + package_name + '/config/tuned', glob('config/tuned/*.yaml')),
        ('share/' + package_name + '/config/tuned_ideal', glob('config/tuned_ideal/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='GIST-ILC maintainers',
    maintainer_email='maintainers@users.noreply.gistilcon.example',
    description='The experiment core: scenario, loop, learning, metrics, results, offline.',
    license='Apache-2.0',
)
