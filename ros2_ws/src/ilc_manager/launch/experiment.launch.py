"""
Launch the five-node GIST-ILC graph with the packaged scenario (needs a full ROS install).

    ros2 launch ilc_manager experiment.launch.py output_dir:=/tmp/gist trials:=8

The same executables and YAML as ``gantry-experiment --backend graph``; the manager
exits after the trials, and its exit ends the launch. On the pip route, where ``launch``
is not available, ``gantry-experiment`` is the tested way to start the graph.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

AXES = ('x1', 'x2', 'y')


def generate_launch_description():
    """Return the plant, three controllers and the manager."""
    scenario = PathJoinSubstitution([FindPackageShare('ilc_manager'), 'config',
                                     'experiment.yaml'])
    executor = {'executor': LaunchConfiguration('executor')}
    plant = Node(package='gantry_sim', executable='plant', name='gantry_sim',
                 parameters=[scenario, executor], output='screen')
    controllers = [
        Node(package='gist_controller', executable='controller',
             name=f'gist_controller_{axis}',
             parameters=[scenario, executor, {'axis': axis}], output='screen')
        for axis in AXES]
    manager = Node(package='ilc_manager', executable='manager', name='ilc_manager',
                   parameters=[scenario, executor, {
                       'trials': ParameterValue(LaunchConfiguration('trials'), value_type=int),
                       'output_dir': LaunchConfiguration('output_dir'),
                       'bag_storage': LaunchConfiguration('bag_storage')}],
                   output='screen')
    return LaunchDescription([
        DeclareLaunchArgument('output_dir', description='Results folder (new or empty)'),
        DeclareLaunchArgument('trials', default_value='8'),
        DeclareLaunchArgument('bag_storage', default_value='mcap',
                              description='mcap, sqlite3 or none'),
        DeclareLaunchArgument('executor', default_value='events',
                              description='events or single_threaded'),
        plant, *controllers, manager,
        RegisterEventHandler(OnProcessExit(target_action=manager,
                                           on_exit=[EmitEvent(event=Shutdown())])),
    ])
