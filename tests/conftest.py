"""
Shared fixtures: an isolated ROS domain per test, and a fresh rclpy Context.

Every test that touches ROS gets its own ROS_DOMAIN_ID and localhost-only discovery,
so tests never see each other's nodes (nor a user's graph).
"""

import itertools
import os

import pytest
from hypothesis import HealthCheck, settings

# Hypothesis failures must replay: 'ci' draws the same examples on every run, and both
# profiles print the blob that @reproduce_failure replays. No deadline: a 2-core machine
# under load is slow, not wrong. Loaded here, before any test module builds its settings.
# The parent is explicit: hypothesis itself loads its own 'ci' when CI is set at all (even
# CI=false), and a profile without a parent would inherit that.
_DEFAULT = settings.get_profile('default')
settings.register_profile('ci', _DEFAULT, derandomize=True, print_blob=True, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile('dev', _DEFAULT, print_blob=True, deadline=None)


def hypothesis_profile() -> str:
    """Return $HYPOTHESIS_PROFILE if set, else 'ci' under CI (CI=true) and 'dev' otherwise."""
    in_ci = os.environ.get('CI', '').lower() not in ('', '0', 'false')
    return os.environ.get('HYPOTHESIS_PROFILE') or ('ci' if in_ci else 'dev')


settings.load_profile(hypothesis_profile())

TEST_DOMAINS = range(20, 102)
"""The domain IDs tests take (gantry-experiment's own runs start below)."""
_PREFERRED = itertools.count(20 + (os.getpid() % 30) * 2)


def pytest_collection_modifyitems(items) -> None:
    """
    Mark every test that takes a ROS domain (:func:`domain_id`, or :func:`ros` through it) graph.

    A test needs its own domain only to start ROS 2 nodes, so the marker cannot be forgotten
    on such a test: ``-m 'not graph'`` (``make test-fast``) leaves out all of them.
    """
    for item in items:
        if 'domain_id' in getattr(item, 'fixturenames', ()):
            item.add_marker(pytest.mark.graph)


@pytest.fixture
def domain_id(monkeypatch) -> int:
    """
    Give the test its own ROS_DOMAIN_ID and localhost-only discovery.

    The ID is claimed on this machine for the test's duration
    (:func:`gantry_common.domains.claim_domain`), so two test sessions, or a test and a
    gantry-experiment run, never share a domain.
    """
    from gantry_common.domains import claim_domain
    value, claim = claim_domain(next(_PREFERRED), TEST_DOMAINS)
    monkeypatch.setenv('ROS_DOMAIN_ID', str(value))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    yield value
    claim.close()


class RosHarness:
    """A fresh Context and SingleThreadedExecutor, and helpers that wait with deadlines."""

    def __init__(self, domain: int, overrides=()) -> None:
        """Initialise rclpy on a new Context with the packaged scenario and overrides."""
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        from ilc_core.scenario_file import default_scenario_path

        args = ['--ros-args', '--params-file', str(default_scenario_path())]
        for text in overrides:
            args += ['-p', text]
        self.context = Context()
        rclpy.init(args=args, context=self.context, domain_id=domain,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes = []

    def add(self, node):
        """Add a node to the executor; it is destroyed at the end of the test."""
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def spin_until(self, condition, timeout: float = 10.0, what: str = 'a condition'):
        """Spin until ``condition()`` is true; fail the test after ``timeout`` seconds."""
        import time
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                pytest.fail(f'timed out after {timeout} s waiting for {what}')
            self.executor.spin_once(timeout_sec=0.01)

    def call(self, client, request=None, timeout: float = 10.0):
        """Call a service (default: an empty request) with call_async; return the answer."""
        assert client.wait_for_service(timeout_sec=timeout), f'{client.srv_name} not ready'
        future = client.call_async(request or client.srv_type.Request())
        self.executor.spin_until_future_complete(future, timeout_sec=timeout)
        assert future.done(), f'no answer from {client.srv_name} within {timeout} s'
        return future.result()

    def close(self) -> None:
        """Destroy the nodes and shut the Context down."""
        import rclpy
        self.executor.shutdown()
        for node in self.nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture
def ros(domain_id):
    """Return a factory of :class:`RosHarness` (one per call), all closed after the test."""
    harnesses = []

    def start(overrides=()):
        harness = RosHarness(domain_id, overrides)
        harnesses.append(harness)
        return harness

    yield start
    for harness in harnesses:
        harness.close()
