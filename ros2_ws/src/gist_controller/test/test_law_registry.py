"""The law registry loads a law's module only when the law is looked up."""

import json
import os
import subprocess
import sys

import pytest

from gist_controller import laws

HEAVY_SCIPY = ('scipy.linalg', 'scipy.signal', 'scipy.stats')
"""The parts of scipy that cost memory (pid_ilc's filter takes signal, noilc linalg)."""
PROBE = f'HEAVY = {HEAVY_SCIPY!r}\n' + '''
import json, sys
from gist_controller.laws import law_names, law_named, law_of_block
names = law_names()
assert law_of_block('nothing_has_this') is None
before = sorted(m for m in sys.modules if m.startswith('gist_controller.laws.'))
law = law_named(sys.argv[1])
after = sorted(m for m in sys.modules if m.startswith('gist_controller.laws.'))
print(json.dumps({'names': names, 'before': before, 'after': after,
                  'scipy': [m for m in HEAVY if m in sys.modules],
                  'scipy_package': 'scipy' in sys.modules, 'block': law.block}))
'''


NODE_PROBE = f'HEAVY = {HEAVY_SCIPY!r}\n' + '''
import json, sys
import rclpy
from rclpy.context import Context
from rclpy.signals import SignalHandlerOptions
from gantry_common import interface as api
from gantry_common.domains import claim_domain
from gist_controller.controller_node import ControllerNode
domain, claim = claim_domain(20 + 60, range(20, 102))
context = Context()
rclpy.init(args=['--ros-args', '--params-file', sys.argv[1]],
           context=context, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
node = ControllerNode(api.controller_node('x1'), context=context)
law = node.get_parameter('controller.law').value
node.destroy_node()
rclpy.shutdown(context=context)
print(json.dumps({'law': law, 'scipy': [m for m in HEAVY if m in sys.modules],
                  'numba': 'numba' in sys.modules,
                  'laws': sorted(m for m in sys.modules
                                 if m.startswith('gist_controller.laws.'))}))
'''


def probe(name: str, jit: str = '1') -> dict:
    """Look ``name`` up in a fresh interpreter (``GANTRY_JIT=jit``); return what it imported."""
    done = subprocess.run([sys.executable, '-c', PROBE, name], capture_output=True,
                          text=True, timeout=120, env=dict(os.environ, GANTRY_JIT=jit))
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


@pytest.mark.graph
@pytest.mark.parametrize('jit', ['1', '0'])
def test_a_controller_node_of_the_default_law_loads_no_scipy(jit):
    """
    A controller node of the packaged scenario (GIST) loads neither scipy.signal nor stats.

    Compiled, numba's own start-up imports scipy.linalg (its BLAS check, numba/np/linalg.py);
    as plain Python (``GANTRY_JIT=0``) the node loads neither numba nor any heavy scipy.
    The scenario's path is found here, since ilc_core's scenario file reader loads the
    learning filters (scipy.signal), which the node itself does not need.
    """
    from ilc_core.scenario_file import default_scenario_path
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', GANTRY_JIT=jit)
    done = subprocess.run([sys.executable, '-c', NODE_PROBE, str(default_scenario_path())],
                          capture_output=True, text=True, timeout=120, env=env)
    assert done.returncode == 0, done.stderr
    seen = json.loads(done.stdout.strip().splitlines()[-1])
    assert seen['law'] == laws.DEFAULT_LAW == 'gist'
    assert seen['laws'] == ['gist_controller.laws.base', 'gist_controller.laws.gist']
    assert seen['numba'] is (jit == '1')
    assert seen['scipy'] == (['scipy.linalg'] if jit == '1' else []), seen['scipy']


def test_the_static_table_agrees_with_every_law_module():
    """Each built-in name's module exports a LAW of that name with the stated gain block."""
    for name, block in laws.BUILT_IN_BLOCKS.items():
        law = laws.BUILT_IN_LAWS[name]
        assert (law.name, law.block) == (name, block)
        assert laws.law_of_block(block) is law


def test_names_and_membership_import_no_law():
    """Listing the laws and asking whether a name is built in import no law module."""
    seen = probe('gist')
    assert seen['before'] == ['gist_controller.laws.base']
    assert tuple(seen['names'])[:6] == tuple(laws.BUILT_IN_BLOCKS)


@pytest.mark.parametrize('jit', ['1', '0'])
@pytest.mark.parametrize('name, scipy', [('gist', []), ('st', []), ('gst', []), ('pid', []),
                                         ('pid_ilc', list(HEAVY_SCIPY)),
                                         ('noilc', ['scipy.linalg'])])
def test_a_law_brings_only_what_it_needs(name, scipy, jit):
    """
    The sliding-mode laws and the PID run without scipy's heavy parts; the ILCs load theirs.

    As plain Python (``GANTRY_JIT=0``) a law without scipy leaves the scipy package itself
    unimported; compiled, numba's start-up imports the package (not its heavy parts).
    """
    seen = probe(name, jit)
    assert f'gist_controller.laws.{name}' in seen['after']
    assert seen['scipy'] == scipy
    if jit == '0':
        assert seen['scipy_package'] is bool(scipy)
    loaded = {m.rsplit('.', 1)[1] for m in seen['after']} - {'base'}
    # a law, the laws it builds on, and the ILCs' design-loop model
    assert loaded <= {name, 'gist', 'st', 'pid', 'loop_model'}, loaded


def test_an_unknown_built_in_name_is_a_key_error():
    """The mapping behaves as one: an unknown name is missing, not imported."""
    assert 'nope' not in laws.BUILT_IN_LAWS
    with pytest.raises(KeyError):
        laws.BUILT_IN_LAWS['nope']
    assert len(laws.BUILT_IN_LAWS) == len(list(laws.BUILT_IN_LAWS)) == 6
