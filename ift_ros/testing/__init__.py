"""What the tests and the scripts that drive graphs share: DDS domains under machine-wide locks, the graph as a
subprocess or in-process, the judge of a tuned controller on the true plant, and the bad-input probes.

Nothing in the rest of ``ift_ros`` imports this package; it imports the rest (the top layer, tests/test_layers.py).
"""
