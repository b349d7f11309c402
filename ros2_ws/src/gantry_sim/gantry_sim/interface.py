"""
Names of the graph's topics, services and joints: the interface every node shares.

ROS-free, so the cores, the tools and the tests use the same names as the nodes.
See the README's API section for types, QoS and units.
"""

AXES = ('x1', 'x2', 'y')
"""Carriage (joint) names, in state, message and file order."""

NAMESPACE = '/gantry'

JOINT_STATES = f'{NAMESPACE}/joint_states'
"""sensor_msgs/JointState: carriage states of sample k (m, m/s; effort: force in N)."""
REFERENCE = f'{NAMESPACE}/reference'
"""sensor_msgs/JointState: r (position) and r_dot (velocity) of sample k per axis."""
COMMAND = f'{NAMESPACE}/command'
"""sensor_msgs/JointState: name [axis], effort [u in A], stamped with the sample."""
TRIAL = f'{NAMESPACE}/trial'
"""std_msgs/UInt32: the trial about to run (latched by the manager)."""
MEMORY = f'{NAMESPACE}/memory'
"""std_msgs/String: the memory document m_i for the announced trial (latched)."""
TRIAL_STATUS = f'{NAMESPACE}/trial_status'
"""diagnostic_msgs/DiagnosticStatus: the plant's trial state (latched)."""
TRIAL_SUMMARY = f'{NAMESPACE}/trial_summary'
"""std_msgs/String: JSON summary of each finished trial (latched)."""
CLOCK = '/clock'

PLANT_NODE = 'gantry_sim'
MANAGER_NODE = 'ilc_manager'
CONTROLLER_NODE_PREFIX = 'gist_controller_'

DIAGNOSTIC_FIELDS = ('s', 'phi', 'rho', 'v', 'u_st', 'u_ilc', 'u')
"""The per-sample diagnostics of a controller, in message order."""


def controller_node(axis: str) -> str:
    """Return the node name of the controller of one axis."""
    return CONTROLLER_NODE_PREFIX + axis


def diagnostics_topic(axis: str) -> str:
    """Return the diagnostics topic of one axis (sensor_msgs/JointState by field name)."""
    return f'{NAMESPACE}/{axis}/diagnostics'


def reset_service(node: str) -> str:
    """Return the std_srvs/Trigger reset service of a node."""
    return f'/{node}/reset'


START_TRIAL = f'/{PLANT_NODE}/start_trial'
"""std_srvs/Trigger: start the trial the plant was reset for."""
PLANT_STATUS = f'/{PLANT_NODE}/status'
"""std_srvs/Trigger: read-only; the trial status as JSON in the answer's message."""

# Trial states reported on TRIAL_STATUS (DiagnosticStatus.values['state']).
STATE_IDLE = 'idle'
STATE_READY = 'ready'
STATE_RUNNING = 'running'
STATE_DONE = 'done'
STATE_ABORTED = 'aborted'

EXECUTORS = ('single_threaded', 'events')
"""rclpy executors a node can spin on (its ``executor`` parameter)."""
