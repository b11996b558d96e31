# One experiment of a batch (RunExperiments): the fields of a RunExperiment request, and where its u_aux comes from.
uint64 experiment_id 0
string kind "nominal"
float64[] u_aux_m           # auxiliary reference injection, m
float64 duration_s 0.0      # s; 0 = the scenario trajectory's
bool reference true         # false: at standstill (r = 0, no feedforward), e.g. FRF identification
uint64 controller_version 0 # wait until the stage runs this ControllerRealisation.version; 0 = any
string[] signals            # the answer's trace carries only these signals (t_s, r_m, y_m, ...); none = all
float64 excitation_rms_m 0.0      # > 0: the stage makes the identification excitation itself (see RunExperiment)
float64 excitation_f_max_hz 0.0
int32 u_aux_from -1         # >= 0: u_aux is the error e_m of the batch's experiment at this index (an earlier one),
                            # as the stage measured it (u_aux_m empty): IFT experiment II takes experiment I's error
