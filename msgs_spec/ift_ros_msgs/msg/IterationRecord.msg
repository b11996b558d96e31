# One IFT iteration.
uint32 iteration
string[] parameter_names
float64[] parameters
float64 cost              # J
float64 cost_e            # J_e
float64 g_db              # dB
float64 gamma             # step size
uint32 inner_iterations
bool accepted
string note
