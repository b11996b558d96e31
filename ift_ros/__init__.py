"""ift-ros: testbed emulator and IFT tuner for high-precision motion stages."""
