"""The core's emulate room: the emulated testbed: the 10 kHz loop, the testbed, traces, and the rig
protocol the tuner sees.
"""
