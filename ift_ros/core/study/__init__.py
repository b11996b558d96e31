"""The core's study room: many campaigns at once: the robustness study, the true-plant oracle, the rule for comparing
results.
"""
