"""The core's study room: many campaigns at once: the robustness study, its true-plant judge, the true-plant oracle,
the rule for comparing results.
"""
