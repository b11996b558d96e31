"""Numerical core: pure NumPy/SciPy, no ROS. Its rooms, each using only those listed before it:

* :mod:`~ift_ros.core.declare`: one declaration per setting (field metadata every interface derives from);
* :mod:`~ift_ros.core.model`: LTI tools, plants, the controller, disturbances, trajectories;
* :mod:`~ift_ros.core.emulate`: the 10 kHz loop, the testbed, traces, the rig protocol;
* :mod:`~ift_ros.core.identify`: the FRF estimate and the Nyquist test on it;
* :mod:`~ift_ros.core.tune`: IFT, feedforward and ripple tuning, the gate, the campaign, autotune;
* :mod:`~ift_ros.core.study`: many campaigns, the true-plant oracle, the rule for comparing results;
* :mod:`~ift_ros.core.scenario`, :mod:`~ift_ros.core.records`, :mod:`~ift_ros.core.recorded`: scenario files and
  the plain-data records of a campaign.
"""
