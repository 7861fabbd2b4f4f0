"""
Scenario tests of a user's controller against the simulator (doc/scenarios.md).

``sim.Sim`` (the handle the pytest fixture ``sim`` yields), ``scenario`` (YAML scenarios and
their criteria), ``metrics``, ``processes``; ``plugin`` is the pytest plugin. Nothing here is
imported with the package, so loading the plugin costs a pytest run nothing.
"""
