"""The core's identify room: what is read off the measurements: the FRF estimate and the Nyquist test on it."""
