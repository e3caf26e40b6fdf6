"""Real processes on loopback for test fixtures and benchmarks: ``tland pad --sim``
(:mod:`sim.testing.pad`) and ``tland registry`` / its router (:mod:`sim.testing.registry`).

Production code never imports this package (tests/test_layers.py holds it to that); tests,
experiments and benchmarks do.
"""
