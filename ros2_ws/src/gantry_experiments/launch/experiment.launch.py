"""
Launch the five-node GIST-ILC graph with the packaged scenario (needs a full ROS install).

    ros2 launch gantry_experiments experiment.launch.py output_dir:=/tmp/gist trials:=8
    ros2 launch gantry_experiments experiment.launch.py output_dir:=/tmp/gist use_sim_time:=true

The same executables and YAML as ``gantry-experiment --backend graph``; the manager
exits after the trials, and its exit ends the launch. On the pip route, where ``launch``
is not available, ``gantry-experiment`` is the tested way to start the graph.
"""

import os

from launch import LaunchDescription
from launch.actions import (DeclareLaunchArgument, EmitEvent, RegisterEventHandler,
                            SetEnvironmentVariable)
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

from gantry_common.dds import PROFILE_VARIABLE, profile_path
from gantry_common.interface import MANAGER_NODE, expected_graph


def generate_launch_description():
    """Return the nodes of the expected graph: plant, three controllers, manager."""
    scenario = PathJoinSubstitution([FindPackageShare('ilc_core'), 'config',
                                     'experiment.yaml'])
    executor = {'executor': LaunchConfiguration('executor'),
                'use_sim_time': ParameterValue(LaunchConfiguration('use_sim_time'),
                                               value_type=bool)}
    run_options = {
        'trials': ParameterValue(LaunchConfiguration('trials'), value_type=int),
        'output_dir': LaunchConfiguration('output_dir'),
        'bag_storage': LaunchConfiguration('bag_storage')}
    nodes = {}
    for spec in expected_graph():
        parameters = [scenario, executor]
        if spec.axis is not None:
            parameters.append({'axis': spec.axis})
        if spec.name == MANAGER_NODE:
            parameters.append(run_options)
        nodes[spec.name] = Node(package=spec.package, executable=spec.executable,
                                name=spec.name, parameters=parameters, output='screen')
    return LaunchDescription([
        # The graph's Fast DDS profile, unless one is set (gantry_common/config/fastdds.xml).
        SetEnvironmentVariable(PROFILE_VARIABLE,
                               os.environ.get(PROFILE_VARIABLE) or str(profile_path())),
        DeclareLaunchArgument('output_dir', description='Results folder (new or empty)'),
        DeclareLaunchArgument('trials', default_value='8'),
        DeclareLaunchArgument('bag_storage', default_value='mcap',
                              description='mcap, sqlite3 or none'),
        DeclareLaunchArgument('executor', default_value='events',
                              description='events or single_threaded'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description="true: every node's ROS clock follows /clock"),
        *nodes.values(),
        RegisterEventHandler(OnProcessExit(target_action=nodes[MANAGER_NODE],
                                           on_exit=[EmitEvent(event=Shutdown())])),
    ])
