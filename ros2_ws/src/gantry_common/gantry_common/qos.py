"""
The QoS profiles of the graph, one named helper per kind of data.

- Samples (states, reference, commands, diagnostics) are RELIABLE because the loop is
  lock-step: a lost state or command would stall the trial until the watchdog aborts
  it. They are VOLATILE because a late joiner must never act on an old sample. The
  depth is large (SAMPLE_DEPTH) so that a recorder that falls behind the lock-step
  (the manager is not part of it) loses nothing: reliable keep-last drops the oldest
  unacknowledged sample once the history is full.
- On the wall clock a controller reads the states with depth 1 (state_reader_qos): a
  state that waited in its queue while a newer one came is stale, so the controller acts on
  the newest and skips the rest, as a real-time loop skips missed cycles, instead of
  working through a backlog of commands that would all be late. The writer stays reliable
  with its deep history, so every other reader (a recorder) still gets every sample.
- Learned memory, the trial announcement, the plant's trial status and the per-trial
  summary are RELIABLE and TRANSIENT_LOCAL with depth 1: state that a node which
  starts or restarts late must still get, and of which only the newest value counts.
- /clock is RELIABLE, depth 1, volatile: rclpy's TimeSource subscribes best-effort,
  which a reliable publisher serves, and only the newest time matters.
- /diagnostics is RELIABLE, volatile, depth 10, as ROS's diagnostic_updater publishes it:
  rqt_robot_monitor, the aggregator and Foxglove subscribe either way.
- An observer that only wants to know where the loop is (a test's watcher, a monitor)
  subscribes to samples BEST_EFFORT with depth 1: it sees the newest sample, never a
  backlog, and a slow observer never holds a reliable writer back.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

SAMPLE_DEPTH = 2000
"""History per sample topic: two seconds of samples at 1 kHz, more than one trial."""


def _profile(depth: int, reliability: ReliabilityPolicy,
             durability: DurabilityPolicy) -> QoSProfile:
    """Return a keep-last profile: each helper below is one choice of these three."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=reliability,
                      durability=durability)


def sample_qos() -> QoSProfile:
    """Return the QoS of per-sample data: reliable, volatile, deep history."""
    return _profile(SAMPLE_DEPTH, ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE)


def state_reader_qos(wall: bool) -> QoSProfile:
    """Return the QoS of a controller's states: per-sample, or newest only on the wall clock."""
    if wall:
        return _profile(1, ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE)
    return sample_qos()


def latched_qos() -> QoSProfile:
    """Return the QoS of state that late joiners need: reliable, transient-local."""
    return _profile(1, ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL)


def monitor_qos() -> QoSProfile:
    """Return the QoS of an observer of samples: best effort, newest value only."""
    return _profile(1, ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.VOLATILE)


def clock_qos() -> QoSProfile:
    """Return the QoS of /clock: reliable, newest value only."""
    return _profile(1, ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE)


def diagnostics_qos() -> QoSProfile:
    """Return the QoS of /diagnostics: reliable, volatile, depth 10 (diagnostic_updater's)."""
    return _profile(10, ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE)
