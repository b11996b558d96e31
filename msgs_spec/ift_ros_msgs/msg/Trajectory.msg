# An experiment's reference by its parameters: the stage builds it and evaluates it in closed form
# (docs/stage-contract.md, "The reference"). type "" = none given: the stage runs its own reference (contract 1.0).
# Every number is given in full: the scenario's defaults of keys it leaves out are filled in by the sender.
string type                 # "scan_and_return" | "point_to_point" | ""
float64 scan_velocity_m_s   # m/s, finite, non-zero (negative: the move goes the negative way)
float64 a_max_m_s2          # m/s^2, > 0
float64 j_max_m_s3          # m/s^3, > 0
float64 scan_time_s         # s, > 0: the constant-velocity time of each move
float64 lead_time_s         # s, >= 0: rest before the first move
float64 dwell_time_s        # s, >= 0: scan_and_return's rest after each move (0 for point_to_point)
float64 settle_time_s       # s, >= 0: point_to_point's rest after its move (0 for scan_and_return)
float64 s_max_m_s4          # m/s^4: 0 = third order (constant jerk); > 0 = snap-limited, the jerk ramps at +-s_max
