# Surviving mutants of scripts/mutation.py's module modal_fit that no test can tell apart from the code, each with why.
# An entry names the function and the mutated line(s) as mutmut writes them (the diff's + lines, stripped, joined by
# " / "). An entry that matches no surviving mutant is stale, and the script says so.

- function: welch_kernel
  mutated: 'big = np.exp(+2j * np.pi * np.outer(nu, n) / nper) @ w'
  why: the Hann window w is real, so the sum with exp(+...) is the complex conjugate of the sum with exp(-...), and |W|^2 is the same double
- function: fit_mode
  mutated: 'fine = fb[:, None] - kernel.offsets_bins[None, :] * df'
  why: the offsets and the kernel weights are symmetric about 0 (|W(-nu)| = |W(nu)| for a real window), so the same points get the same weights, summed in reverse order (rounding only)
- function: fit_mode
  mutated: 'coef = np.linalg.lstsq(basis / np.abs(pb)[:, None], pb / np.abs(pb), )[0]'
  why: rcond defaults to None from numpy 2.0 (the venv's 2.4); on numpy 1.26 the default cuts singular values below eps instead of eps * max(M, N), and three columns on >= 8 distinct frequencies are nowhere near that singular
- function: fit_mode
  mutated: 'mag = np.abs(coef) - 1e-300'
  why: 1e-300 is below half an ulp of any |coef| above 1e-284, so the scale is the same double; a coefficient that small is no FRF's (m/N)
