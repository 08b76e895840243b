r"""The glue of one system's compiled flow between switching instants, generated with
its prediction's ([`hybridkit.kernels.module_source`][hybridkit.kernels.module_source]).

``flow_rk45`` integrates the closed loop of eqs. (5) and (3) in one mode from one
switching instant to the next, as ``scipy.integrate.solve_ivp`` does with ``RK45``
(the reference plant, [`hybridkit.running.simulation`][hybridkit.running.simulation]):
the Dormand-Prince pair with scipy's own coefficients (``scipy.integrate.RK45``'s
tableau, passed in), its first step (Hairer, Norsett & Wanner, *Solving ODEs I*, II.4),
its step-size control and its quartic dense output at the sample times; the system's
stop guards as terminal events, a margin falling through zero between two steps
located by Brent's method on the dense output to ``4 eps``, as scipy's events are.

The reference $w_d(t)$ and every parameter (a moving obstacle's centre) are linear in
time, ``start + velocity (t - t0)``, evaluated in the kernel at every stage; a run whose
reference or parameters are not is integrated by ``solve_ivp``
([`hybridkit.kernels.flow`][hybridkit.kernels.flow] decides).

``flow_rk45`` returns ``FLOW_REACHED_END`` when it reached the end of the piece,
``FLOW_STOPPED`` when a stop guard fired (``report`` = ``[samples reached, guard index,
instant]``), and ``FLOW_NOT_INTEGRATED`` where it cannot integrate the piece as
``solve_ivp`` would: a singular or non-finite right-hand side, a step below scipy's
least, or an event that Brent's method does not bracket or does not locate in 100
iterations (where scipy's ``brentq`` raises). The caller then integrates the piece with
``solve_ivp``, which raises the library's error for it. It allocates its scratch once a
piece; the functions it calls allocate nothing and count no references
([`numba_options`][hybridkit.kernels.compile.numba_options]).
"""

from __future__ import annotations

from hybridkit.kernels.compile import decorator

FLOW_REACHED_END, FLOW_STOPPED, FLOW_NOT_INTEGRATED = 0, 1, -1
"""What ``flow_rk45`` returns: it reached the piece's end, a stop guard fired, or it
cannot integrate the piece as ``solve_ivp`` would (the caller then does)."""

_FLOW = """
N_STOPS = {stops}


{no_allocation}
def _stop_margins(
    q, trig, det, mask, constants, p, support, centre, ends, work, indices, flags, out
):
{stop_calls}    return


{no_allocation}
def _linear_at(t, linear, out):
    # each entry start + velocity (t - t0), from the rows of linear
    for k in range(out.shape[0]):
        out[k] = linear[0, k] + linear[1, k] * (t - linear[2, k])


{no_allocation}
def _flow_rate(
    t, y, mask, reference, gain, parameters, constants, k_n, rcond, out, gradient, info,
    desired, v, p, rate_space,
):
    # (w', u) at (t, y), as the Python closed loop computes it; False where the numpy
    # path would raise (a non-finite state or rate, a singular A~)
    for i in range(N_Q):
        if not math.isfinite(y[i]):
            return False
    _linear_at(t, reference, desired)
    for i in range(N_W):  # v = w_d' - K (w - w_d), eq. (5)
        feedback = 0.0
        for j in range(N_W):
            feedback += gain[i, j] * (y[j] - desired[j])
        v[i] = reference[1, i] - feedback
    _linear_at(t, parameters, p)
    evaluation, states = rate_space
    _closed_loop_rate(
        y, mask, v, p, constants, k_n, rcond, out, gradient, info, evaluation, states
    )
    if info[1] != 0.0 or info[2] == 0.0:
        return False
    for i in range(N_Q):
        if not math.isfinite(out[i]):
            return False
    return True


{no_allocation}
def _stop_values(t, y, mask, stop_parameters, stop_constants, sp, out, space):
    A, B, dA, At, Bt, active_rows, G, L, support, centre, ends, guard_work, indices, flags, trig = (
        space
    )
    count, det, factored = _evaluate(y, trig, mask, active_rows, A, B, dA, At, Bt, G, L)
    _linear_at(t, stop_parameters, sp)
    _stop_margins(
        y, trig, det, mask, stop_constants, sp, support, centre, ends, guard_work, indices,
        flags, out,
    )


{no_allocation}
def _dense(t, t_old, h, y_old, Q, out):
    # scipy's RkDenseOutput: y_old + h Q [x, x^2, x^3, x^4], x = (t - t_old) / h
    x = (t - t_old) / h
    for i in range(N_Q):
        power = 1.0
        total = 0.0
        for k in range(Q.shape[1]):
            power *= x
            total += Q[i, k] * power
        out[i] = h * total + y_old[i]


{no_allocation}
def _rms(values):
    total = 0.0
    for i in range(values.shape[0]):
        total += values[i] * values[i]
    return math.sqrt(total) / math.sqrt(values.shape[0])


{no_allocation}
def _event_root(
    index, t_old, t_new, h, y_old, Q, mask, stop_parameters, stop_constants, sp, margins,
    y, space,
):
    # Brent's method on margin(t, y(t)) over [t_old, t_new], xtol = rtol = 4 eps
    tolerance = 4.0 * np.finfo(np.float64).eps
    x_previous, x_current = t_old, t_new
    _dense(x_previous, t_old, h, y_old, Q, y)
    _stop_values(x_previous, y, mask, stop_parameters, stop_constants, sp, margins, space)
    f_previous = margins[index]
    _dense(x_current, t_old, h, y_old, Q, y)
    _stop_values(x_current, y, mask, stop_parameters, stop_constants, sp, margins, space)
    f_current = margins[index]
    if f_previous == 0.0:
        return x_previous
    if f_current == 0.0:
        return x_current
    if (f_previous < 0.0) == (f_current < 0.0):  # not bracketed: scipy's brentq raises
        return np.nan
    x_block, f_block = 0.0, 0.0
    step_previous, step_current = 0.0, 0.0
    for _ in range(100):
        if f_previous != 0.0 and f_current != 0.0 and (f_previous < 0.0) != (f_current < 0.0):
            x_block, f_block = x_previous, f_previous
            step_previous = step_current = x_current - x_previous
        if abs(f_block) < abs(f_current):
            x_previous, x_current, x_block = x_current, x_block, x_current
            f_previous, f_current, f_block = f_current, f_block, f_current
        delta = (tolerance + tolerance * abs(x_current)) / 2.0
        bisection = (x_block - x_current) / 2.0
        if f_current == 0.0 or abs(bisection) < delta:
            return x_current
        if abs(step_previous) > delta and abs(f_current) < abs(f_previous):
            if x_previous == x_block:  # secant
                trial = -f_current * (x_current - x_previous) / (f_current - f_previous)
            else:  # inverse quadratic interpolation
                slope_previous = (f_previous - f_current) / (x_previous - x_current)
                slope_block = (f_block - f_current) / (x_block - x_current)
                trial = -f_current * (f_block * slope_block - f_previous * slope_previous) / (
                    slope_block * slope_previous * (f_block - f_previous)
                )
            if 2.0 * abs(trial) < min(abs(step_previous), 3.0 * abs(bisection) - delta):
                step_previous, step_current = step_current, trial
            else:
                step_previous = step_current = bisection
        else:
            step_previous = step_current = bisection
        x_previous, f_previous = x_current, f_current
        if abs(step_current) > delta:
            x_current += step_current
        else:
            x_current += delta if bisection > 0.0 else -delta
        _dense(x_current, t_old, h, y_old, Q, y)
        _stop_values(x_current, y, mask, stop_parameters, stop_constants, sp, margins, space)
        f_current = margins[index]
    return np.nan  # not converged in 100 iterations: scipy's brentq raises


@njit(cache=True)
def flow_rk45(
    y0, t0, t_bound, t_eval, mask, reference, gain, parameters, stop_parameters, constants,
    stop_constants, k_n, rcond, rtol, atol, tableau_a, tableau_b, tableau_c, tableau_e,
    tableau_p, states, final, report,
):
    A, B, dA, At, Bt, active_rows, G, L, work, Gm, unit, packed, right, scratch, column = (
        evaluation_workspace(ROWS, N_W, N_PHI, N_Q)
    )
    support, centre, ends, guard_work, indices, flags = guard_workspace(
        N_POINTS, N_BODIES, DIMENSION, N_Q, N_W
    )
    trig = np.zeros(TRIG)
    space = (
        A, B, dA, At, Bt, active_rows, G, L, support, centre, ends, guard_work, indices, flags,
        trig,
    )
    rate_space = (
        evaluation_workspace(ROWS, N_W, N_PHI, N_Q),
        (np.zeros(N_PHI), np.zeros(TRIG), np.zeros(EXPRESSION_TRIG)),
    )
    n_stages = tableau_b.shape[0]
    K = np.zeros((n_stages + 1, N_Q))
    gradient, info = np.zeros(N_Q), np.zeros(3)
    desired, v = np.zeros(N_W), np.zeros(N_W)
    p, sp = np.zeros(parameters.shape[1]), np.zeros(stop_parameters.shape[1])
    margins, margins_new, scratch_margins = np.zeros(N_STOPS), np.zeros(N_STOPS), np.zeros(N_STOPS)
    y, y_old, trial = y0.copy(), np.zeros(N_Q), np.zeros(N_Q)
    f = np.zeros(N_Q)
    scaled = np.zeros(N_Q)
    Q = np.zeros((N_Q, tableau_p.shape[1]))
    exponent = -1.0 / 5.0  # RK45's error estimator is of order 4
    interval = abs(t_bound - t0)
    if interval == 0.0:
        return {not_integrated}
    _stop_values(t0, y, mask, stop_parameters, stop_constants, sp, margins, space)
    if not _flow_rate(
        t0, y, mask, reference, gain, parameters, constants, k_n, rcond, f, gradient, info,
        desired, v, p, rate_space,
    ):
        return {not_integrated}
    # the first step, as scipy's select_initial_step
    for i in range(N_Q):
        scaled[i] = y[i] / (atol + abs(y[i]) * rtol)
    d0 = _rms(scaled)
    for i in range(N_Q):
        scaled[i] = f[i] / (atol + abs(y[i]) * rtol)
    d1 = _rms(scaled)
    h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
    h0 = min(h0, interval)
    for i in range(N_Q):
        trial[i] = y[i] + h0 * f[i]
    if not _flow_rate(
        t0 + h0, trial, mask, reference, gain, parameters, constants, k_n, rcond, K[0],
        gradient, info, desired, v, p, rate_space,
    ):
        return {not_integrated}
    for i in range(N_Q):
        scaled[i] = (K[0, i] - f[i]) / (atol + abs(y[i]) * rtol)
    d2 = _rms(scaled) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / 5.0)
    h_abs = min(100.0 * h0, h1, interval)
    t = t0
    sample = 0
    while True:
        min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
        if h_abs < min_step:
            h_abs = min_step
        rejected = False
        while True:
            if h_abs < min_step:
                return {not_integrated}
            t_new = t + h_abs
            if t_new > t_bound:
                t_new = t_bound
            h = t_new - t
            h_abs = abs(h)
            for i in range(N_Q):
                K[0, i] = f[i]
            for s in range(1, n_stages):
                for i in range(N_Q):
                    total = 0.0
                    for j in range(s):
                        total += K[j, i] * tableau_a[s, j]
                    trial[i] = y[i] + total * h
                if not _flow_rate(
                    t + tableau_c[s] * h, trial, mask, reference, gain, parameters, constants,
                    k_n, rcond, K[s], gradient, info, desired, v, p, rate_space,
                ):
                    return {not_integrated}
            for i in range(N_Q):
                total = 0.0
                for j in range(n_stages):
                    total += K[j, i] * tableau_b[j]
                trial[i] = y[i] + h * total
            if not _flow_rate(
                t + h, trial, mask, reference, gain, parameters, constants, k_n, rcond,
                K[n_stages], gradient, info, desired, v, p, rate_space,
            ):
                return {not_integrated}
            for i in range(N_Q):
                total = 0.0
                for j in range(n_stages + 1):
                    total += K[j, i] * tableau_e[j]
                scaled[i] = total * h / (atol + max(abs(y[i]), abs(trial[i])) * rtol)
            error_norm = _rms(scaled)
            if error_norm < 1.0:
                if error_norm == 0.0:
                    factor = 10.0
                else:
                    factor = min(10.0, 0.9 * error_norm**exponent)
                if rejected:
                    factor = min(1.0, factor)
                h_abs *= factor
                break
            h_abs *= max(0.2, 0.9 * error_norm**exponent)
            rejected = True
        t_old = t
        t = t_new
        for i in range(N_Q):
            y_old[i] = y[i]
            y[i] = trial[i]
            f[i] = K[n_stages, i]
        for i in range(N_Q):  # the dense output's Q = K^T P
            for k in range(tableau_p.shape[1]):
                total = 0.0
                for j in range(n_stages + 1):
                    total += K[j, i] * tableau_p[j, k]
                Q[i, k] = total
        _stop_values(t, y, mask, stop_parameters, stop_constants, sp, margins_new, space)
        fired = -1
        t_fired = np.inf
        for e in range(N_STOPS):  # a margin falling through zero (solve_ivp's direction -1)
            if margins[e] >= 0.0 and margins_new[e] <= 0.0:
                root = _event_root(
                    e, t_old, t, h, y_old, Q, mask, stop_parameters, stop_constants, sp,
                    scratch_margins, trial, space,
                )
                if not math.isfinite(root):
                    return {not_integrated}
                if root < t_fired:
                    fired, t_fired = e, root
        if fired >= 0:
            t = t_fired
            _dense(t, t_old, h, y_old, Q, y)
        while sample < t_eval.shape[0] and t_eval[sample] <= t:
            _dense(t_eval[sample], t_old, h, y_old, Q, states[sample])
            sample += 1
        report[0] = sample
        if fired >= 0:
            for i in range(N_Q):
                final[i] = y[i]
            report[1] = fired
            report[2] = t
            return {stopped}
        for e in range(N_STOPS):
            margins[e] = margins_new[e]
        if t >= t_bound:
            for i in range(N_Q):
                final[i] = y[i]
            return {reached_end}
"""


def flow_source(stop_count: int, stop_calls: str) -> str:
    """The flow's glue: ``flow_rk45`` over ``stop_count`` stop guards whose margins
    ``stop_calls`` writes into ``out`` (the calls of their kernels, as the glue's
    ``guard_margins`` has them)."""
    return _FLOW.format(
        no_allocation=decorator(allocates=False),
        stops=stop_count,
        stop_calls=stop_calls or "    pass\n",
        reached_end=FLOW_REACHED_END,
        stopped=FLOW_STOPPED,
        not_integrated=FLOW_NOT_INTEGRATED,
    )
