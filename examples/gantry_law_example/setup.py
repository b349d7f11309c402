"""Install the gantry_law_example package: one law, registered under gantry.laws."""

from setuptools import find_packages, setup

package_name = 'gantry_law_example'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='GIST-ILC maintainers',
    maintainer_email='maintainers@users.noreply.gistilcon.example',
    description='An example control law plugin for the gantry.',
    license='Apache-2.0',
    # The law's name is the entry point's name; its object is a gist_controller.laws.Law.
    entry_points={
        'gantry.laws': ['pd_learn = gantry_law_example.law:LAW'],
    },
)
