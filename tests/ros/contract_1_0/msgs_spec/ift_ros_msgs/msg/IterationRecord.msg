# One IFT iteration.
uint32 iteration
string[] parameter_names
float64[] parameters       # the parameters this iteration's experiments ran with
float64[] parameters_next  # the update (equal to parameters when not accepted)
float64 cost              # J
float64 cost_e            # J_e
float64 g_db              # constraint g at parameters on the measured FRF, dB (NaN: n/a)
float64 g_next_db         # g predicted for parameters_next, dB (NaN: n/a)
float64 gamma             # step size
uint32 inner_iterations
bool accepted
string note
uint64[] experiment_ids   # the experiments that fed this iteration
