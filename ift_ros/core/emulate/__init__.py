"""The core's emulate room: the emulated testbed: the 10 kHz loop, the testbed, traces, and the executor
protocol the tuner sees.
"""
