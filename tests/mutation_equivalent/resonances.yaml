# Surviving mutants of scripts/mutation.py's module resonances that no test can tell apart from the code, each with why.
# An entry names the function and the mutated line(s) as mutmut writes them (the diff's + lines, stripped, joined by
# " / "). An entry that matches no surviving mutant is stale, and the script says so.

- function: estimate_std_db
  mutated: 'c = np.clip(np.asarray(coherence, dtype=float), 1e-6, None)'
  why: a coherence above 1 gives max(1 - c, 0) = 0 over a positive finite sqrt(2 n c), so the std is 0 clipped at 1 or not
- function: estimate_std_db
  mutated: 'c = np.clip(np.asarray(coherence, dtype=float), 1e-6, 2.0)'
  why: a coherence above 1 gives max(1 - c, 0) = 0 over a positive finite sqrt(2 n c), so the std is 0 clipped at 1 or at 2
- function: estimate_std_db
  mutated: 'c = np.clip(np.asarray(coherence, dtype=None), 1e-6, 1.0)'
  why: the coherence is a float64 FloatArray by contract, and an integer array is promoted to float64 by the float bounds of np.clip, so the values are the same
- function: estimate_std_db
  mutated: 'c = np.clip(np.asarray(coherence, ), 1e-6, 1.0)'
  why: the coherence is a float64 FloatArray by contract, and an integer array is promoted to float64 by the float bounds of np.clip, so the values are the same
- function: find_resonances
  mutated: 'if 0 <= i < len(f) - 1:'
  why: scipy's find_peaks never returns the first or last index (a peak needs a neighbour on each side), so 0 < i holds for every i
- function: find_resonances
  mutated: 'if 0 < i <= len(f) - 1:'
  why: scipy's find_peaks never returns the last index, so i < len(f) - 1 holds for every i
- function: find_resonances
  mutated: 'if 0 < i < len(f) + 1:'
  why: scipy's find_peaks never returns the last index, so i < len(f) - 1 holds for every i
- function: find_resonances
  mutated: 'f_r, peak = None'
  why: the branch runs only for i = 0 or i = len(f) - 1, which scipy's find_peaks never returns (the branch is unreachable)
- function: find_resonances
  mutated: 'f_r, peak = float(None), float(r_db[i])'
  why: the branch runs only for i = 0 or i = len(f) - 1, which scipy's find_peaks never returns (the branch is unreachable)
- function: find_resonances
  mutated: 'f_r, peak = float(f[i]), float(None)'
  why: the branch runs only for i = 0 or i = len(f) - 1, which scipy's find_peaks never returns (the branch is unreachable)
- function: find_resonances
  mutated: 'f_r = float(f[i] + np.clip(shift, None, 0.5) * (f[i + 1] - f[i - 1]) / 2.0)'
  why: at a local maximum (y1 > y0, y1 >= y2) the shift is 0.5 (a - b) / (a + b) with a = y1 - y0 > 0, b = y1 - y2 >= 0, within (-0.5, 0.5], so the clip acts only on a rounding of 1e-16 of a bin (equivalent within the contract)
- function: find_resonances
  mutated: 'peak = float(y1 - 0.25 * (y0 - y2) * np.clip(shift, None, 0.5))'
  why: at a local maximum (y1 > y0, y1 >= y2) the shift is 0.5 (a - b) / (a + b) with a = y1 - y0 > 0, b = y1 - y2 >= 0, within (-0.5, 0.5], so the clip acts only on a rounding of 1e-16 of a bin (equivalent within the contract)
- function: find_resonances
  mutated: 'f_r = float(f[i] + np.clip(shift, -0.5, None) * (f[i + 1] - f[i - 1]) / 2.0)'
  why: at a local maximum (y1 > y0, y1 >= y2) the shift is 0.5 (a - b) / (a + b) with a = y1 - y0 > 0, b = y1 - y2 >= 0, within (-0.5, 0.5], so the clip acts only on a rounding of 1e-16 of a bin (equivalent within the contract)
- function: find_resonances
  mutated: 'peak = float(y1 - 0.25 * (y0 - y2) * np.clip(shift, -0.5, None))'
  why: at a local maximum (y1 > y0, y1 >= y2) the shift is 0.5 (a - b) / (a + b) with a = y1 - y0 > 0, b = y1 - y2 >= 0, within (-0.5, 0.5], so the clip acts only on a rounding of 1e-16 of a bin (equivalent within the contract)
- function: find_resonances
  mutated: 'f_r = float(f[i] + np.clip(shift, -1.5, 0.5) * (f[i + 1] - f[i - 1]) / 2.0)'
  why: at a local maximum (y1 > y0, y1 >= y2) the shift is 0.5 (a - b) / (a + b) with a = y1 - y0 > 0, b = y1 - y2 >= 0, within (-0.5, 0.5], so the clip acts only on a rounding of 1e-16 of a bin (equivalent within the contract)
- function: find_resonances
  mutated: 'peak = float(y1 - 0.25 * (y0 - y2) * np.clip(shift, -1.5, 0.5))'
  why: at a local maximum (y1 > y0, y1 >= y2) the shift is 0.5 (a - b) / (a + b) with a = y1 - y0 > 0, b = y1 - y2 >= 0, within (-0.5, 0.5], so the clip acts only on a rounding of 1e-16 of a bin (equivalent within the contract)
- function: find_resonances
  mutated: 'f_r = float(f[i] + np.clip(shift, -0.5, 1.5) * (f[i + 1] - f[i - 1]) / 2.0)'
  why: at a local maximum (y1 > y0, y1 >= y2) the shift is 0.5 (a - b) / (a + b) with a = y1 - y0 > 0, b = y1 - y2 >= 0, within (-0.5, 0.5], so the clip acts only on a rounding of 1e-16 of a bin (equivalent within the contract)
- function: find_resonances
  mutated: 'peak = float(y1 - 0.25 * (y0 - y2) * np.clip(shift, -0.5, 1.5))'
  why: at a local maximum (y1 > y0, y1 >= y2) the shift is 0.5 (a - b) / (a + b) with a = y1 - y0 > 0, b = y1 - y2 >= 0, within (-0.5, 0.5], so the clip acts only on a rounding of 1e-16 of a bin (equivalent within the contract)
- function: welch_averages
  mutated: 'return max(1, int(((duration_s - settle_s) - n_seg) / (0.5 * n_seg)) + 1)'
  why: int() and floor division differ only for a negative quotient, where either count plus one is at most 1 and max(1, ...) gives 1
- function: refine_resonances
  mutated: 'fine = np.linspace(fit.f_lo_hz, fit.f_hi_hz, 64 * max(round((fit.f_hi_hz - fit.f_lo_hz) * df), 1) + 1)'
  why: a finer grid than 64 points per bin; the fitted mode's peak is read to within 1e-4 dB on either, closer on the finer, so no oracle independent of the grid can tell them apart
- function: refine_resonances
  mutated: 'fine = np.linspace(fit.f_lo_hz, fit.f_hi_hz, 64 * max(round((fit.f_hi_hz + fit.f_lo_hz) / df), 1) + 1)'
  why: a finer grid than 64 points per bin; the fitted mode's peak is read to within 1e-4 dB on either, closer on the finer, so no oracle independent of the grid can tell them apart
- function: refine_resonances
  mutated: 'fine = np.linspace(fit.f_lo_hz, fit.f_hi_hz, 64 * max(round((fit.f_hi_hz - fit.f_lo_hz) / df), 2) + 1)'
  why: a mode is fitted on at least 8 uniform FRF points (fit_mode refuses fewer), so its band spans at least 7 bins and the rounded count is never below 2, where the floor of 1 or 2 would act
