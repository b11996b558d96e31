"""Numerical core: plants, controllers, simulation, FRF and tuning. Pure NumPy/SciPy, no ROS."""
