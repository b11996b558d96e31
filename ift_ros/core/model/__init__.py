"""The core's model room: the stage and its controller as models: LTI tools, plants (wafer stage, mass-damper,
modal), the controller, disturbances, trajectories.
"""
