# A batch of consecutive loop samples streamed while an experiment runs.
builtin_interfaces/Time stamp
uint64 experiment_id
uint64 first_index   # sample index of the first element
float64 ts_s         # sample time, s
float64[] r_m        # reference position, m
float64[] y_m        # measured position, m
float64[] e_m        # tracking error, m
float64[] force_n    # total force, N
