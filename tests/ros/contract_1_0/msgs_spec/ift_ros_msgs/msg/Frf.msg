# A measured frequency response function.
builtin_interfaces/Time stamp
uint64 experiment_id
string method          # estimation method
string quantity        # e.g. "plant m/N"
float64[] f_hz         # frequency, Hz
float64[] re           # real part, in the unit of quantity
float64[] im           # imaginary part, in the unit of quantity
float64[] coherence    # magnitude-squared coherence, 0..1
float64[] noise_f_hz       # frequencies of noise_psd, Hz (empty: the output's noise was not estimated)
float64[] noise_psd        # the output's noise the excitation does not explain, one-sided PSD, m^2/Hz
