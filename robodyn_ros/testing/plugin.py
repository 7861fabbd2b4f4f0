"""
The pytest plugin (entry point ``pytest11``): the ``sim`` fixture and the ``sim`` marker.

``sim`` yields a started ``robodyn_ros.testing.sim.Sim``, built from the test's ``sim``
marker (``@pytest.mark.sim('unicycle', params={...}, lockstep=True)``, the arguments of
``Sim``); the run's bag is written to ``<tmp_path>/sim_run`` at teardown, then the user's
processes, the node and the domain are released. Imports nothing of ROS until a test uses it.
"""

import pytest


def pytest_configure(config):
    """Register the marker."""
    config.addinivalue_line('markers', 'sim(config=None, **options): the options of the sim '
                            'fixture (robodyn_ros.testing.sim.Sim)')


@pytest.fixture
def sim(request, tmp_path):
    """Yield a started simulator on simulated time in a ROS domain of its own (``Sim``)."""
    from robodyn_ros.testing.sim import Sim
    marker = request.node.get_closest_marker('sim')
    args, kwargs = (marker.args, marker.kwargs) if marker else ((), {})
    with Sim(*args, **kwargs) as handle:
        yield handle
        handle.write_bag(tmp_path / 'sim_run')
