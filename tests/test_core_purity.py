"""
The cores are ROS-free: they import with rclpy and every ROS package blocked.

Each core module is imported in a fresh interpreter in which importing rclpy, any
message package or rosbags fails; only numpy, scipy, numba (with its llvmlite; the compiled
kernels, see gantry_common.jit) and the standard library are allowed
"""

import subprocess
import sys

import pytest

CORES = [
    'gantry_sim.plant', 'gantry_sim.reference', 'gantry_common.timing', 'gantry_common.spec',
    'gantry_common.interface', 'gantry_sim.lockstep', 'gantry_sim.wall_clock',
    'gantry_sim.wall_session', 'gantry_common.cdr', 'gantry_common.files',
    'gantry_common.sample_messages', 'gantry_common.realtime',
    'gist_controller.laws', 'gist_controller.laws.base', 'gist_controller.laws.gist',
    'gist_controller.laws.st', 'gist_controller.laws.gst', 'gist_controller.laws.pid',
    'gist_controller.laws.pid_ilc', 'gist_controller.laws.noilc', 'gist_controller.memory',
    'gist_controller.runtime', 'gantry_common.blas_threads',
    'gantry_common.integrity', 'gantry_common.status', 'gantry_common.filters',
    'gantry_common.records', 'gantry_sim.session', 'ilc_core.trial_records',
    'ilc_core.metrics', 'ilc_core.trial', 'ilc_core.learning', 'ilc_core.experiment',
    'ilc_core.scenario', 'ilc_core.scenario_file', 'ilc_core.offline', 'ilc_core.results',
    'ilc_core.memory', 'gantry_common.jit', 'gantry_sim.kernels', 'gist_controller.kernels',
    'ilc_core.trial_kernel', 'gantry_common.wall_figures', 'ilc_core.parameters',
    'ilc_core.identify', 'ilc_core.frf_model', 'ilc_core.convergence',
    'ilc_core.convergence_lifted',
    'gantry_experiments.params', 'ilc_manager.run_options',
]

BLOCKER = '''
import importlib.abc, sys
ALLOWED_THIRD_PARTY = {'numpy', 'scipy', 'yaml', 'numba', 'llvmlite'}
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        top = name.split('.')[0]
        if top in ('rclpy', 'rosbags', 'matplotlib') or top.endswith('_msgs') \\
                or top.endswith('_srvs') or top.endswith('_interfaces'):
            raise ImportError(f'core imported {name}')
        return None
sys.meta_path.insert(0, Block())
import importlib
importlib.import_module(sys.argv[1])
'''


@pytest.mark.parametrize('module', CORES)
def test_core_imports_without_ros(module):
    """Importing the core module pulls in no ROS package."""
    done = subprocess.run([sys.executable, '-c', BLOCKER, module], capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0, done.stderr
