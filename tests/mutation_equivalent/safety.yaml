# Surviving mutants of scripts/mutation.py's module safety that no test can tell apart from the code, each with why.
# An entry names the function and the mutated line(s) as mutmut writes them (the diff's + lines, stripped, joined by
# " / "). An entry that matches no surviving mutant is stale, and the script says so.

- function: check_controller
  mutated: g = constraint_g(params, frf, bound, None) if bound is not None else float("nan")
  why: c is C(e^jw) of the same controller on the same FRF; without it constraint_g computes the same numbers again
- function: check_controller
  mutated: g = constraint_g(params, frf, bound, ) if bound is not None else float("nan")
  why: c defaults to None, and constraint_g then computes the same C(e^jw) again
- function: check_controller
  mutated: g = constraint_g(None, frf, bound, c) if bound is not None else float("nan")
  why: with c given, sensitivity_db reads params nowhere (it only realises params when c is None)
- function: check_controller
  mutated: return SafetyVerdict(True, g, stab, )
  why: SafetyVerdict's reason defaults to the same empty string
- function: judge
  mutated: return check_controller(candidate, frf, )
  why: check_controller's bound defaults to None, what the line passes
- function: campaign_within_gate
  mutated: "if excess >= 1e-9:"
  why: differs only when the excess is exactly 1e-9 dB, a float coincidence; +0.5e-9 allowed and +2e-9 refused pin the side
