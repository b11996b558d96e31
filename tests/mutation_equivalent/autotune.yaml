# Surviving mutants of scripts/mutation.py's module autotune that no test can tell apart from the code, each with why.
# An entry names the function and the mutated line(s) as mutmut writes them (the diff's + lines, stripped, joined by
# " / "). An entry that matches no surviving mutant is stale, and the script says so.

- function: refine_step
  mutated: scale = float(np.max(np.abs(pr.gradient * d))) or 2.0
  why: the fallback is taken only for a zero gradient, where x = 0 is the model's stationary point SLSQP starts and stays at, and the step is refused as no decrease whatever the scale
- function: refine_step
  mutated: return np.full(len(pr.frf.f_hz), +1e3) if q is None else np.asarray(pr.limit_db - q[0])
  why: SLSQP's iterates reach the model's minimum without heeding the marker of an invalid controller (seen on steps past Nyquist, the final digits alone differ); the step is then shortened into the valid range whatever the marker
- function: refine_step
  mutated: return np.full(len(pr.frf.f_hz), -1001.0) if q is None else np.asarray(pr.limit_db - q[0])
  why: any value far below every attainable margin marks an invalid controller; -1001 and -1000 dB differ only in SLSQP's last digits
- function: refine_step
  mutated: cons.append(opt.LinearConstraint(a[:, :m], -a[:, m], ))
  why: LinearConstraint's ub defaults to np.inf, what the line passes
- function: refine_step
  mutated: method=None,
  why: scipy.optimize.minimize chooses SLSQP itself when constraints are given, and cons always holds the |S| constraint
- function: refine_step
  mutated: "(line removed)"
  why: the removed method="SLSQP" is what scipy.optimize.minimize chooses itself when constraints are given (cons always holds the |S| constraint)
- function: refine_step
  mutated: "options={\"maxiter\": 101, \"ftol\": 1e-12},"
  why: SLSQP converges on these quadratic models in far fewer than 100 iterations; a 101st is never reached
- function: AutotuneResult.summary
  mutated: "+ (f\", low-pass {lp.f_hz:.1f} Hz\" if (lp is not None) or True else \"\")"
  why: ControllerParams refuses a missing low-pass (the PID needs a roll-off), so lp is never None
- function: _final
  mutated: "if s_max is not None or frf is not None:"
  why: run_autotune passes s_max and frf together or neither, so or and and agree on every call
- function: run_autotune
  mutated: raise CampaignCancelledError(None)
  why: run_autotune catches its own CampaignCancelledError and words the result itself ("cancelled after N iterations"); the exception's message is read nowhere
- function: run_autotune
  mutated: check_stop(None)
  why: where the cancel came from only goes into the message of a CampaignCancelledError that run_autotune catches and never reads
- function: run_autotune
  mutated: rho_next=np.asarray(rho_next, dtype=None).copy(),
  why: rho_next is a feedback_vector or a StepSolution's rho, float64 arrays already
- function: run_autotune
  mutated: rho_next=np.asarray(rho_next, ).copy(),
  why: rho_next is a feedback_vector or a StepSolution's rho, float64 arrays already
- function: refine_step
  mutated: x = np.clip(np.asarray(res.x, dtype=None), lo, hi)
  why: SLSQP's res.x is a float64 array already
- function: refine_step
  mutated: x = np.clip(np.asarray(res.x, ), lo, hi)
  why: SLSQP's res.x is a float64 array already
- function: refine_step
  mutated: last = None
  why: last is read only in a note written after a refusal or a step out of the valid range, each of which sets it first
- function: refine_step
  mutated: edge = bool(np.any(np.abs(xs) > 0.98 * pr.radius))
  why: differs only when a step lands exactly on 0.98 of the radius, a float coincidence of SLSQP's solution
- function: gate_candidate
  mutated: "if over >= 1e-9:"
  why: differs only when max|S| exceeds the limit by exactly 1e-9 dB; 0.5e-9 accepted and 2e-9 refused pin the side
- function: rho_named
  mutated: values = dict(zip(fb, params.feedback_vector(fb), strict=None)) if fb else {}
  why: feedback_vector(fb) returns one value per name of fb, so the zip's lengths are always equal and strict= changes nothing
- function: rho_named
  mutated: values = dict(zip(fb, params.feedback_vector(fb), )) if fb else {}
  why: feedback_vector(fb) returns one value per name of fb, so the zip's lengths are always equal and strict= changes nothing
- function: rho_named
  mutated: values = dict(zip(fb, params.feedback_vector(fb), strict=False)) if fb else {}
  why: feedback_vector(fb) returns one value per name of fb, so the zip's lengths are always equal and strict= changes nothing
- function: rho_named
  mutated: return np.array([values[n] for n in names], dtype=None)
  why: every value is a float (a declared float field or a feedback_vector entry), so numpy infers float64 either way
- function: rho_named
  mutated: return np.array([values[n] for n in names], )
  why: every value is a float (a declared float field or a feedback_vector entry), so numpy infers float64 either way
- function: refine_step
  mutated: key = np.asarray(x, dtype=None).tobytes()
  why: 'the memo key of SLSQP''s iterate: x is a float64 array already, so its bytes are the same'
- function: refine_step
  mutated: key = np.asarray(x, ).tobytes()
  why: 'the memo key of SLSQP''s iterate: x is a float64 array already, so its bytes are the same'
- function: refine_step
  mutated: 'if not memo or memo[0][1] != key:'
  why: the memo only saves recomputing |S| for an x just seen; comparing the cached value with the key is always unequal, so |S| is recomputed each time, the same values (speed only)
- function: refine_step
  mutated: 'if not screen.widen(np.asarray(res.x, dtype=None)):'
  why: SLSQP's res.x is a float64 array already
- function: refine_step
  mutated: 'if not screen.widen(np.asarray(res.x, )):'
  why: SLSQP's res.x is a float64 array already
- function: refine_step
  mutated: x = np.clip(np.asarray(res.x, dtype=float), None, hi)
  why: SLSQP keeps its iterates within the bounds it is given (it projects on them), so the clip's other side never acts
- function: refine_step
  mutated: x = np.clip(np.asarray(res.x, dtype=float), lo, None)
  why: SLSQP keeps its iterates within the bounds it is given (it projects on them), so the clip's other side never acts
- function: run_autotune
  mutated: reason = gate(new) if (new != current) or True else ""
  why: 'gating an unchanged set gates current again, which passed the same deterministic gate when it was applied: the verdict is the same empty reason'
- function: run_autotune
  mutated: return
  why: the loop's break is the feedforward part's last statement, so returning from the part there is the same
- function: run_autotune
  mutated: 'last_solution: StepSolution | None = ""'
  why: last_solution is read from the second iteration on, and the first always designs a step (trust_radius0 >= trust_radius_min by the settings' check, and a second iteration means the first was not the last), which sets it
- function: gate_candidate
  mutated: "if g_mid[k] >= epsilon_db:"
  why: differs only when |S| between two points exceeds S_b by exactly epsilon in floating point, a coincidence no FRF within the contract is built to hit
- function: refinement_box
  mutated: pairs = [box.get(n.rsplit(".", )[-1], (-math.inf, math.inf)) for n in names]
  why: a refined name holds at most one dot (notchN.key, lp_f_hz), so every split of it ends in the same key
- function: refinement_box
  mutated: pairs = [box.get(n.split(".", 1)[-1], (-math.inf, math.inf)) for n in names]
  why: a refined name holds at most one dot (notchN.key, lp_f_hz), so every split of it ends in the same key
- function: refinement_box
  mutated: pairs = [box.get(n.rsplit(".", 2)[-1], (-math.inf, math.inf)) for n in names]
  why: a refined name holds at most one dot (notchN.key, lp_f_hz), so every split of it ends in the same key
- function: refinement_box
  mutated: return np.array([p[0] for p in pairs], dtype=None), np.array([p[1] for p in pairs], dtype=float)
  why: every bound is a Python float (the box's numbers and math.inf), which NumPy makes float64 without the dtype
- function: refinement_box
  mutated: return np.array([p[0] for p in pairs], ), np.array([p[1] for p in pairs], dtype=float)
  why: every bound is a Python float (the box's numbers and math.inf), which NumPy makes float64 without the dtype
- function: refinement_box
  mutated: return np.array([p[0] for p in pairs], dtype=float), np.array([p[1] for p in pairs], dtype=None)
  why: every bound is a Python float (the box's numbers and math.inf), which NumPy makes float64 without the dtype
- function: refinement_box
  mutated: return np.array([p[0] for p in pairs], dtype=float), np.array([p[1] for p in pairs], )
  why: every bound is a Python float (the box's numbers and math.inf), which NumPy makes float64 without the dtype
