"""
Names of the graph's topics, services and joints: the interface every node shares.

ROS-free, so the cores, the tools and the tests use the same names as the nodes.
See docs/graph.md (the manual's API section) for types, QoS and units.
"""

from __future__ import annotations

from dataclasses import dataclass

AXES = ('x1', 'x2', 'y')
"""Carriage (joint) names, in state, message and file order."""

NAMESPACE = '/gantry'

JOINT_STATES = f'{NAMESPACE}/joint_states'
"""sensor_msgs/JointState: carriage states of sample k (m, m/s; effort: force in N)."""
REFERENCE = f'{NAMESPACE}/reference'
"""sensor_msgs/JointState: r and r_dot of sample k per axis; only in the bags, per sample."""
REFERENCE_TRAJECTORY = f'{NAMESPACE}/reference_trajectory'
"""trajectory_msgs/JointTrajectory: the whole trial's r, r_dot at t = k Ts (latched)."""
PLANT_RECORD = f'{NAMESPACE}/trial_record/plant'
"""gantry_interfaces/PlantRecord: the plant's record of a finished trial (latched)."""
COMMAND = f'{NAMESPACE}/command'
"""sensor_msgs/JointState: name [axis], effort [u in A], stamped with the sample."""
TRIAL = f'{NAMESPACE}/trial'
"""gantry_interfaces/TrialAnnouncement: the attempt about to run (latched)."""
MEMORY = f'{NAMESPACE}/memory'
"""std_msgs/String: the memory document m_i for the announced trial (latched)."""
TRIAL_STATUS = f'{NAMESPACE}/trial_status'
"""gantry_interfaces/TrialStatus: the plant's trial state (latched)."""
TRIAL_SUMMARY = f'{NAMESPACE}/trial_summary'
"""std_msgs/String: JSON summary of each finished trial (latched)."""
EFFORT_MEANING = {
    JOINT_STATES: 'N: the force applied over the previous period (0 at k = 0)',
    COMMAND: 'A: the motor current command u, not a force; its force is plant.k_f * u in N',
}
"""What ``JointState.effort`` holds on each topic that carries one. ROS means a force (N, or
N*m) by effort, which the states carry; a command carries the current that the drive's
current loop is given, as a real drive is commanded (the plant's force is k_f * u). The bags
note it in metadata.yaml's ``custom_data`` (``<topic>.effort``), the live view and the
export in their channels' metadata (``effort``)."""
CLOCK = '/clock'
"""rosgraph_msgs/Clock: t_k of the latest sample; what use_sim_time follows."""
DIAGNOSTICS = '/diagnostics'
"""diagnostic_msgs/DiagnosticArray: each node's health at 1 Hz (ROS's common topic, on which
monitoring tools of any node publish: not a guarded topic of :func:`expected_publishers`)."""
ABORT_REQUEST = f'{NAMESPACE}/abort_request'
"""std_msgs/String: a controller or the manager asks the plant to abort the running trial."""

PLANT_NODE = 'gantry_sim'
MANAGER_NODE = 'ilc_manager'
CONTROLLER_NODE_PREFIX = 'gist_controller_'

DIAGNOSTIC_FIELDS = ('s', 'phi', 'rho', 'v', 'u_st', 'u_ilc', 'u')
"""The per-sample diagnostics of a controller, in message order."""


def controller_node(axis: str) -> str:
    """Return the node name of the controller of one axis."""
    return CONTROLLER_NODE_PREFIX + axis


def diagnostics_topic(axis: str) -> str:
    """Return the diagnostics topic of one axis (gantry_interfaces/AxisDiagnostics)."""
    return f'{NAMESPACE}/{axis}/diagnostics'


def record_topic(axis: str) -> str:
    """Return the trial-record topic of one axis' controller (ControllerRecord)."""
    return f'{NAMESPACE}/trial_record/{axis}'


PLANT_RECORD_FIELDS = ('trial', 'attempt', 'k', *(f'pos_{a}' for a in AXES),
                       *(f'vel_{a}' for a in AXES), *(f'force_{a}' for a in AXES),
                       *(f'u_{a}' for a in AXES))
"""Columns of the plant's record, one row per sample: what it published and received."""
CONTROLLER_RECORD_FIELDS = ('trial', 'attempt', 'k', 'position', 'velocity', 'r', 'r_dot',
                            *DIAGNOSTIC_FIELDS)
"""Columns of a controller's record, one row per sample: what it measured, used and sent."""


def reset_service(node: str) -> str:
    """Return the reset service of a node (gantry_interfaces/Reset)."""
    return f'/{node}/reset'


START_TRIAL = f'/{PLANT_NODE}/start_trial'
"""gantry_interfaces/StartTrial: start the attempt the plant was reset for."""
PLANT_STATUS = f'/{PLANT_NODE}/status'
"""gantry_interfaces/GetStatus: read-only; the plant's trial status."""

# Trial states reported on TRIAL_STATUS (as TrialStatus.state codes).
STATE_IDLE = 'idle'
STATE_READY = 'ready'
STATE_RUNNING = 'running'
STATE_DONE = 'done'
STATE_ABORTED = 'aborted'

MANAGER_FAILURE_PREFIX = f'{MANAGER_NODE} failed: '
"""The manager's last stdout line when it fails; gantry-experiment repeats the reason."""
MANAGER_STALL_PREFIX = f'{MANAGER_NODE} stalled: '
"""The manager's stdout line ``<prefix><node> <instance> <seconds>`` for a node that stopped
answering (instance '-' if it never answered); gantry-experiment with --respawn kills and
restarts that node, if it is still that instance."""
MANAGER_PAUSE_PREFIX = f'{MANAGER_NODE} paused: '
"""The manager's stdout line ``<prefix><phase> <trial>`` when fault injection holds it."""
FAULT_CONTINUE = f'/{MANAGER_NODE}/fault_continue'
"""std_srvs/Trigger: end a pause of the manager's fault injection (``fault_pause_at``)."""

EXECUTORS = ('single_threaded', 'events')
"""rclpy executors a node can spin on (its ``executor`` parameter)."""


@dataclass(frozen=True)
class GraphNode:
    """One node of the expected graph: where ``ros2 run`` finds it and what it publishes."""

    name: str
    package: str
    executable: str
    publishes: tuple[str, ...]
    axis: str | None = None


def expected_graph() -> tuple[GraphNode, ...]:
    """
    Return the five nodes of the graph, in start order, with the topics each publishes.

    The one list that the process runner, the launch file and the integrity guard read:
    a publisher on one of these topics that is not listed here is foreign. Every node also
    publishes its health on :data:`DIAGNOSTICS`, which is not listed: any ROS node may.
    """
    plant = GraphNode(PLANT_NODE, 'gantry_sim', 'plant',
                      (JOINT_STATES, CLOCK, TRIAL_STATUS, PLANT_RECORD))
    controllers = tuple(
        GraphNode(controller_node(axis), 'gist_controller', 'controller',
                  (COMMAND, record_topic(axis), diagnostics_topic(axis), ABORT_REQUEST), axis)
        for axis in AXES)
    manager = GraphNode(MANAGER_NODE, 'ilc_manager', 'manager',
                        (TRIAL, MEMORY, REFERENCE_TRAJECTORY, TRIAL_SUMMARY, ABORT_REQUEST))
    return (plant, *controllers, manager)


def expected_publishers() -> dict[str, frozenset[str]]:
    """Return, per guarded topic, the names of the nodes that may publish on it."""
    publishers: dict[str, set[str]] = {}
    for node in expected_graph():
        for topic in node.publishes:
            publishers.setdefault(topic, set()).add(node.name)
    return {topic: frozenset(names) for topic, names in publishers.items()}
