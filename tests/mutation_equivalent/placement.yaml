# Surviving mutants of scripts/mutation.py's module placement that no test can tell apart from the code, each with why.
# An entry names the function and the mutated line(s) as mutmut writes them (the diff's + lines, stripped, joined by
# " / "). An entry that matches no surviving mutant is stale, and the script says so.

- function: design_loop
  mutated: "if float(np.max(s_db_all(params) - limit_all)) >= 0.0:"
  why: differs only when the largest |S| - (S_b - margin) of a loop is exactly 0.0 in floating point, a coincidence no FRF within the contract is built to hit
- function: design_loop
  mutated: "elif best is not None and fc >= 1.5 * best.fd_hz * 3.0:"
  why: differs only when a geomspace grid crossover equals 1.5 * 3 * (fc_best / 3) exactly in floating point; the grid ratio is 200**(1/59), never a factor of exactly 1.5
- function: design_loop
  mutated: "if q is not None and passes(q) and objective(np.log([q.kp, q.fd_hz, q.fi_hz, q.lowpass.f_hz])) <= objective(x0):"
  why: differs only when a step's objective equals the family point's exactly, i.e. the step is (to the last ulp) the family point itself, and then either choice is the same loop up to exp(log()) rounding
- function: design_loop
  mutated: "below = np.nonzero(loop <= 1.0)[0]"
  why: differs only when |C P| at an FRF point is exactly 1.0 in floating point, a coincidence of the measured data
