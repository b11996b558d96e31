# The gate's reading of one set the tuner judged in a campaign that changes the feedback loop: |S| of the set on
# the campaign's measured FRF against the bound, in the order judged (tuner/sensitivity): every set it applied, and
# every candidate the campaign's gate refused (in autotune, its refinement's refusals are named in the progress
# note only).
builtin_interfaces/Time stamp
string campaign_id
uint32 iteration          # the tuning iteration (1-based) that proposed the set
bool applied              # true: it passed the gate and is in force; false: refused, never applied
string verdict            # "" when applied, else the gate's reason
float64 max_s_db          # max |S| on the FRF, dB
float64 g_db              # max(|S| - S_b) on the FRF, dB (the constraint g of paper 1 eq. 3)
float64[] f_hz            # the FRF's frequencies, Hz
float64[] s_db            # |S| = -20 log10 |1 + C P| there, dB
float64[] bound_db        # S_b there, dB
