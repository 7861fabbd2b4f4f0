"""
sim_node's start-up validation in-process: the node object built as ``main`` builds it.

``SimNode(context=..., parameter_overrides=...)`` runs the same declaration (``declare_all``,
rclpy's own parameters), ``build_config`` and engine construction as the installed
executable; ``main`` prints the ``ParamError`` it raises as one line,
``[robodyn_sim] invalid parameter: <message>``, and exits 2. The messages are written out
here. What only a process can show (the exit code, nothing else printed, no traceback, a
parameter file read from the command line) stays in test_node_process.py and
test_node_validation.py, one case per path.
"""

import pytest
from rclpy.parameter import Parameter
from robodyn_ros.node.params import ParamError
from robodyn_ros.node.sim_node import SimNode
from rosproc import rclpy_context


@pytest.fixture(scope='module')
def context():
    """One rclpy context for the module (nothing is published: the nodes fail to start)."""
    with rclpy_context() as ctx:
        yield ctx


def refusal(context, params):
    """Return the ParamError message of a node started with ``params`` (as ``-p``)."""
    with pytest.raises(ParamError) as err:
        SimNode(context=context,
                parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
    text = str(err.value)
    assert '\n' not in text and 'Traceback' not in text
    return text


# The cases test_node_process.py::test_bad_parameters_refused_at_start ran as processes.
@pytest.mark.parametrize('params, text', [
    ({'model': 'tricycle'}, "parameter 'model': 'tricycle' is not allowed; allowed: unicycle, "
     'diff_drive, bicycle, unicycle_dynamic'),
    ({'wheel_radius': -0.033}, "parameter 'wheel_radius': -0.033 is out of range; allowed: "
     '[1e-06, 100]'),
    ({'publish_rate': 5000.0}, "parameter 'publish_rate': 5000.0 is out of range; allowed: "
     '[1, 1000]'),
    ({'publish_rate': 'fast'}, "parameter 'publish_rate': 'fast' has the wrong type; allowed: "
     'a number'),
    ({'linear.x.max_velocity': 1.0, 'linear.x.min_velocity': 2.0},
     "parameter 'linear.x.min_velocity': 2.0 is above 0; allowed: NaN (= -max_velocity) or a "
     'finite value <= 0'),
    ({'linear.x.max_acceleration': 0.0}, "parameter 'linear.x.max_acceleration': 0.0 is not "
     'allowed; allowed: NaN (off) or a finite value > 0'),
    ({'model': 'unicycle', 'process_noise_std': [0.1, 0.1]}, "parameter 'process_noise_std': "
     '2 values given; allowed: empty (no noise) or 3 values >= 0 (x, y, theta)'),
    ({'model': 'bicycle', 'max_steering_angle': 2.0}, "parameter 'max_steering_angle': 2.0 is "
     'not allowed; allowed: NaN (off) or 0 < value < pi/2'),
    ({'model': 'unicycle', 'integrator': 'rk45'}, "parameter 'integrator': 'rk45' is not "
     'allowed; allowed: auto, exact, rk4, midpoint, euler'),  # adaptive: not offered
    ({'pose_covariance_diagonal': [0.1, -1.0, 0.0, 0.0, 0.0, 0.0]},
     "parameter 'pose_covariance_diagonal': -1.0 is not allowed; allowed: finite values >= 0"),
])
def test_bad_parameters_are_refused_at_start_in_one_line(context, params, text):
    assert refusal(context, params).startswith(text)


# The -p cases test_node_validation.py ran as processes: rclpy's own parameters with a wrong
# type, and an integer printed as an integer.
@pytest.mark.parametrize('name, value, text', [
    ('use_sim_time', 1, "parameter 'use_sim_time': 1 has the wrong type; allowed: true or "
     'false'),
    ('use_sim_time', 'maybe', "parameter 'use_sim_time': maybe has the wrong type; allowed: "
     'true or false'),
    ('start_type_description_service', 5, "parameter 'start_type_description_service': 5 has "
     'the wrong type; allowed: true or false'),
    ('noise_seed', -1, "parameter 'noise_seed': -1 is out of range; allowed: "
     '[0, 4611686018427387904]'),
])
def test_wrong_types_and_integers_are_one_line(context, name, value, text):
    assert refusal(context, {name: value}) == text


def test_valid_parameters_start(context):
    """The seam is not a refusal machine: the same call with good values builds the node."""
    node = SimNode(context=context, parameter_overrides=[
        Parameter('model', value='bicycle'), Parameter('publish_rate', value=100.0)])
    try:
        assert node.config.robot.model == 'bicycle'
        assert node.config.robot.publish_rate == 100.0
    finally:
        node.destroy_node()
