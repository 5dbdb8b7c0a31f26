"""The compiled physics kernel of the simulator (numba): one plant step, and the closed loop.

Everything here works on flat arrays laid out by :mod:`kneesea.sim.physics` (the plant) and
:mod:`kneesea.sim.scenario` (the PC-side program); the index constants below are that layout.
Both drivers — :func:`kneesea.sim.scenario.simulate` and
:class:`kneesea.sim.plant.OrthosisPlant` — call :func:`plant_step`, so there is one model.

Integration (derivation in ``docs/simulator.md``): the plant's linear part in each *mode*
(velocity loop active ``U``, current imposed ``S``, worm wheel locked ``L``) and each *spring
region* (extension side, backlash dead zone, compression side, with that region's stiffness) is
discretised exactly (matrix exponential, computed once), so the spring's remainder held over
the step is a constant; the other nonlinear remainders (gravity, voltage-limited current) are
held over the step; Coulomb friction and the gear efficiency's load-dependent friction are
solved implicitly as a set-valued force on the worm-wheel velocity (stick or slip, never a sign
chatter); a step in which the current enters or leaves its limit, or the deflection changes
spring region, is redone in ``transition_substeps`` sub-steps.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from kneesea.control.compiled import CONTROL_SOURCES, depend_on_sources
from kneesea.control.lti import step_flat
from kneesea.control.torque_estimation import piecewise_linear
from kneesea.control.torque_loop import torque_loop_cycle

Arr = NDArray[np.float64]
IArr = NDArray[np.int64]
Params = tuple[float, ...]
Flags = tuple[int, ...]
State = tuple[float, float, float, float, float]

__all__ = [
    "N_REGIONS",
    "expm_small",
    "plant_advance",
    "plant_step",
    "run_closed_loop",
]

# ---- state vector x -------------------------------------------------------------------------
X_WHEEL, X_WHEEL_VEL, X_PI, X_LOAD, X_LOAD_VEL = 0, 1, 2, 3, 4
N_STATES = 5
STATE_NAMES = (
    "worm-wheel angle (rad)",
    "worm-wheel velocity (rad/s)",
    "velocity-loop integral (rad)",
    "output angle (rad)",
    "output velocity (rad/s)",
)
# ---- inputs u of the discretised modes ------------------------------------------------------
U_OMEGA_D, U_CURRENT, U_TAU_MOTOR, U_TAU_LOAD = 0, 1, 2, 3
N_INPUTS = 4
# ---- modes ----------------------------------------------------------------------------------
MODE_U, MODE_S, MODE_L = 0, 1, 2
# ---- spring regions (the linear part of each is discretised exactly) ------------------------
R_NEG, R_DEAD, R_POS = 0, 1, 2
N_REGIONS = 3
# ---- auxiliary state aux --------------------------------------------------------------------
A_I2T, A_I_HELD, A_Z_SAMPLED, A_TICK, A_CURRENT, A_I2T_TICK, A_I2T_CUT, A_CLAMPED = range(8)
N_AUX = 8
# ---- scalar plant parameters pf -------------------------------------------------------------
(
    P_N,
    P_KT,
    P_KP,
    P_KI,
    P_KA,
    P_K_EXT,
    P_K_COMP,
    P_BACKLASH,
    P_COULOMB,
    P_G_MID,
    P_G_HALF,
    P_I_PEAK,
    P_I_CONT,
    P_V_MAX,
    P_R,
    P_KE,
    P_TAU_TH,
    P_MGD,
    P_HANG,
    P_KG_LIN,
    P_KJ,
    P_REST,
    P_KH,
    P_BH,
    P_H,
    P_H_MICRO,
    P_OMEGA_DIVERGE,
    P_THETA_DIVERGE,
    P_INV_R,
    P_I_CONT_SQ,
    P_I2T_DECAY,
    P_I2T_DECAY_MICRO,
    P_K_NEG,
    P_K_DEAD,
    P_K_POS,
) = range(35)
N_PF = 35
# ---- integer plant flags pi -----------------------------------------------------------------
(
    F_BACKLASH,
    F_ASYM,
    F_FRICTION,
    F_EFFICIENCY,
    F_CURRENT_LIMIT,
    F_I2T,
    F_VOLTAGE_LIMIT,
    F_SAMPLED,
    F_STEPS_PER_TICK,
    F_DYNAMIC_LOAD,
    F_HUMAN,
    F_LOCKED,
    F_MICRO_N,
    F_I2T_STEPS,
) = range(14)
N_PI = 14


@njit(cache=True)
def expm_small(a: Arr) -> Arr:
    """Matrix exponential of a small dense matrix: scaling and squaring with an order-18
    Taylor series on ‖A/2^s‖₁ ≤ 1/2 (truncation below 1e-22). Pure loops, no BLAS threads."""
    n = a.shape[0]
    norm = 0.0
    for j in range(n):
        col = 0.0
        for i in range(n):
            col += abs(a[i, j])
        norm = max(norm, col)
    sq = 0
    while norm > 0.5:
        norm *= 0.5
        sq += 1
    scale = 0.5**sq
    m = a * scale
    result = np.eye(n)
    term = np.eye(n)
    tmp = np.empty((n, n))
    for k in range(1, 19):
        for i in range(n):
            for j in range(n):
                acc = 0.0
                for r in range(n):
                    acc += term[i, r] * m[r, j]
                tmp[i, j] = acc / k
        for i in range(n):
            for j in range(n):
                term[i, j] = tmp[i, j]
                result[i, j] += tmp[i, j]
    for _ in range(sq):
        for i in range(n):
            for j in range(n):
                acc = 0.0
                for r in range(n):
                    acc += result[i, r] * result[r, j]
                tmp[i, j] = acc
        for i in range(n):
            for j in range(n):
                result[i, j] = tmp[i, j]
    return result


@njit(cache=True, inline="always")
def spring_torque(delta: float, P: Params, F: Flags) -> float:
    """True spring torque (N m) for the encoder-frame deflection δ = θ_w − θ_l (rad)."""
    d = delta
    if F[F_BACKLASH]:
        b = P[P_BACKLASH]
        if d > b:
            d = d - b
        elif d < -b:
            d = d + b
        else:
            d = 0.0
    if F[F_ASYM]:
        return P[P_K_COMP] * d if d > 0.0 else P[P_K_EXT] * d
    return P[P_KA] * d


@njit(cache=True, inline="always")
def _region(delta: float, P: Params, F: Flags) -> int:
    """Spring region of the deflection δ (rad): R_NEG, R_DEAD (inside the backlash) or R_POS.

    Consistent with :func:`spring_torque`: within a region the spring torque is affine in δ,
    k_r δ + c_r with k_r = ``P[P_K_NEG + r]``, so the region's matrices carry it exactly.
    """
    if F[F_BACKLASH]:
        b = P[P_BACKLASH]
        if delta > b:
            return R_POS
        if delta < -b:
            return R_NEG
        return R_DEAD
    return R_POS if delta > 0.0 else R_NEG


@njit(cache=True, inline="always")
def _current_bounds(omega_motor: float, cut: bool, P: Params, F: Flags) -> tuple[float, float]:
    """(lo, hi) of the current the drive can deliver at this motor speed (A).

    ``cut``: the I²t model has cut the limit back to the continuous current.
    """
    lo = -np.inf
    hi = np.inf
    if F[F_CURRENT_LIMIT]:
        lim = P[P_I_PEAK]
        if cut:
            lim = P[P_I_CONT]
        lo = -lim
        hi = lim
    if F[F_VOLTAGE_LIMIT]:
        hv = (P[P_V_MAX] - P[P_KE] * omega_motor) * P[P_INV_R]
        lv = (-P[P_V_MAX] - P[P_KE] * omega_motor) * P[P_INV_R]
        # physics first: the voltage bounds what any current controller can do
        if hi > hv:
            hi = hv
        if lo < lv:
            lo = lv
        if lo > hi:  # back-EMF beyond the supply: the closest reachable current
            if hv < lo:
                lo = hv
            else:
                hi = lv
    return lo, hi


@njit(cache=True, inline="always")
def _one_step(
    s: State,
    q: float,
    cut: bool,
    mats: Arr,
    level: int,
    omega_d: float,
    power: bool,
    i_held: float,
    tau_load_ext: float,
    P: Params,
    F: Flags,
) -> tuple[State, float, float, int, int, int, int]:
    """Propagate the state over one step of ``level`` (0: full step, 1: sub-step).

    Returns (state, I²t state, current at the end, limit side at the start, at the end,
    spring region at the start, at the end): the side is −1 / +1 at the lower / upper current
    limit, 0 with the velocity loop in charge (only meaningful for the continuous loop with
    power on).
    """
    th_w, om_w, z, th_l, om_l = s
    n = P[P_N]
    delta = th_w - th_l
    ts = spring_torque(delta, P, F)
    region = _region(delta, P, F)
    k_r = P[P_K_NEG + region]
    tau_m = -(P[P_G_MID] * ts - k_r * delta)
    fric = 0.0
    if F[F_FRICTION]:
        fric += P[P_COULOMB]
    if F[F_EFFICIENCY]:
        fric += P[P_G_HALF] * abs(ts)
    tau_l = 0.0
    if F[F_DYNAMIC_LOAD]:
        tau_l = (
            (ts - k_r * delta)
            - P[P_MGD] * math.sin(th_l - P[P_HANG])
            + P[P_KG_LIN] * th_l
            + P[P_KJ] * P[P_REST]
            + tau_load_ext
        )
    omega_m = n * om_w
    current = 0.0
    mode = MODE_S
    side = 0
    continuous = power and not F[F_SAMPLED] and not F[F_LOCKED]
    if F[F_LOCKED]:
        mode = MODE_L
    elif not power:
        current = 0.0
    elif F[F_SAMPLED]:
        current = i_held
    else:
        icmd = P[P_KP] * (omega_d - omega_m) + P[P_KI] * z
        lo, hi = _current_bounds(omega_m, cut, P, F)
        if icmd > hi:
            current = hi
            side = 1
        elif icmd < lo:
            current = lo
            side = -1
        else:
            current = icmd
            mode = MODE_U
    m = mats[region, mode, level]
    out0 = m[0, 0] * th_w + m[0, 1] * om_w + m[0, 2] * z + m[0, 3] * th_l + m[0, 4] * om_l
    out1 = m[1, 0] * th_w + m[1, 1] * om_w + m[1, 2] * z + m[1, 3] * th_l + m[1, 4] * om_l
    out2 = m[2, 0] * th_w + m[2, 1] * om_w + m[2, 2] * z + m[2, 3] * th_l + m[2, 4] * om_l
    out3 = m[3, 0] * th_w + m[3, 1] * om_w + m[3, 2] * z + m[3, 3] * th_l + m[3, 4] * om_l
    out4 = m[4, 0] * th_w + m[4, 1] * om_w + m[4, 2] * z + m[4, 3] * th_l + m[4, 4] * om_l
    out0 += m[0, 5] * omega_d + m[0, 6] * current + m[0, 7] * tau_m + m[0, 8] * tau_l
    out1 += m[1, 5] * omega_d + m[1, 6] * current + m[1, 7] * tau_m + m[1, 8] * tau_l
    out2 += m[2, 5] * omega_d + m[2, 6] * current + m[2, 7] * tau_m + m[2, 8] * tau_l
    out3 += m[3, 5] * omega_d + m[3, 6] * current + m[3, 7] * tau_m + m[3, 8] * tau_l
    out4 += m[4, 5] * omega_d + m[4, 6] * current + m[4, 7] * tau_m + m[4, 8] * tau_l
    # set-valued Coulomb friction on the worm-wheel velocity (implicit, Moreau-style)
    if fric > 0.0 and mode != MODE_L:
        f = -out1 / m[1, 7]
        if f > fric:
            f = fric
        elif f < -fric:
            f = -fric
        out0 += m[0, 7] * f
        out1 += m[1, 7] * f
        out2 += m[2, 7] * f
        out3 += m[3, 7] * f
        out4 += m[4, 7] * f
    if not power:
        out2 = 0.0
    if F[F_LOCKED]:
        out1 = 0.0
    # I2t winding model, driven by the current at the start of the step
    if F[F_I2T]:
        q += (current * current - q) * (P[P_I2T_DECAY] if level == 0 else P[P_I2T_DECAY_MICRO])
    end_side = side
    current_end = current
    if continuous:
        om_end = n * out1
        icmd_end = P[P_KP] * (omega_d - om_end) + P[P_KI] * out2
        lo, hi = _current_bounds(om_end, cut, P, F)
        if icmd_end > hi:
            current_end = hi
            end_side = 1
        elif icmd_end < lo:
            current_end = lo
            end_side = -1
        else:
            current_end = icmd_end
            end_side = 0
    end_region = _region(out0 - out3, P, F)
    return (out0, out1, out2, out3, out4), q, current_end, side, end_side, region, end_region


@njit(cache=True)
def plant_step(
    s: State,
    q: float,
    i_held: float,
    z_sampled: float,
    tick: int,
    clamped: bool,
    i2t_tick: int,
    cut: bool,
    mats: Arr,
    omega_d: float,
    power: bool,
    tau_load_ext: float,
    slope: float,
    P: Params,
    F: Flags,
) -> tuple[State, float, float, float, int, bool, int, bool, float, float]:
    """One fine step of the plant.

    Parameters
    ----------
    s
        State (θ_w, ω_w, z, θ_l, ω_l).
    q, i_held, z_sampled, tick, clamped
        I²t state (A²); held current, integral, tick counter of the sampled velocity loop and
        whether its held current was clamped to a limit at the last tick.
    i2t_tick, cut
        Steps since the I²t limit was last evaluated; whether it is cut to the continuous
        current. As in the EPOS firmware the model is evaluated every τ/20.
    mats
        Mode matrices (:mod:`kneesea.sim.physics`).
    omega_d
        Physical motor-velocity set-point of the drive (rad/s at the motor).
    power
        Power stage enabled.
    tau_load_ext
        External torque on the load held over the step (N m): human impedance terms and
        active torque (dynamic loads only).
    slope
        Output velocity over the step for prescribed loads (rad/s), ignored otherwise.
    P, F
        Plant parameters and flags (tuples, see :class:`kneesea.sim.physics.PlantModel`).

    Returns
    -------
    tuple
        (state, q, i_held, z_sampled, tick, clamped, i2t_tick, cut, current at the end (A),
        time during the step at the drive's current bound (s): the current limit, the I²t
        cut-back or the voltage limit).
    """
    if F[F_I2T]:
        if i2t_tick % F[F_I2T_STEPS] == 0:
            cut = q >= P[P_I_CONT_SQ]
        i2t_tick += 1
    if not F[F_DYNAMIC_LOAD]:
        s = (s[0], s[1], s[2], s[3], slope)
    h = P[P_H]
    limited = 0.0
    if F[F_SAMPLED]:
        if power:
            spt = F[F_STEPS_PER_TICK]
            if tick % spt == 0:
                om = P[P_N] * s[1]
                err = omega_d - om
                icmd = P[P_KP] * err + P[P_KI] * z_sampled
                lo, hi = _current_bounds(om, cut, P, F)
                i = icmd
                clamped = True
                if i > hi:
                    i = hi
                elif i < lo:
                    i = lo
                else:
                    z_sampled += err * h * spt
                    clamped = False
                i_held = i
            if clamped:
                limited = h
            tick += 1
        else:
            i_held = 0.0
            z_sampled = 0.0
            tick = 0
            clamped = False
    continuous = power and not F[F_SAMPLED] and not F[F_LOCKED]
    s1, q1, cur, side0, side1, reg0, reg1 = _one_step(
        s, q, cut, mats, 0, omega_d, power, i_held, tau_load_ext, P, F
    )
    if (continuous and side1 != side0) or reg1 != reg0:
        # the current entered or left a limit, or the spring's deflection crossed into another
        # region (dead zone, either side) during the step: redo it in sub-steps
        s1 = s
        q1 = q
        hm = P[P_H_MICRO]
        for _k in range(F[F_MICRO_N]):
            s1, q1, cur, sd0, _sd1, _r0, _r1 = _one_step(
                s1, q1, cut, mats, 1, omega_d, power, i_held, tau_load_ext, P, F
            )
            if continuous and sd0 != 0:
                limited += hm
    elif continuous and side0 != 0:
        limited = h
    if F[F_SAMPLED]:
        cur = i_held if power else 0.0
    return s1, q1, i_held, z_sampled, tick, clamped, i2t_tick, cut, cur, limited


@njit(cache=True, inline="always")
def _diverged(s: State, P: Params) -> int:
    """Index of the first state that is not finite or beyond its bound, or −1."""
    for r in range(N_STATES):
        if not math.isfinite(s[r]):
            return r
    if abs(s[X_WHEEL_VEL]) * P[P_N] > P[P_OMEGA_DIVERGE]:
        return X_WHEEL_VEL
    if abs(s[X_LOAD_VEL]) > P[P_OMEGA_DIVERGE] / P[P_N]:
        return X_LOAD_VEL
    if abs(s[X_WHEEL]) > P[P_THETA_DIVERGE]:
        return X_WHEEL
    if abs(s[X_LOAD]) > P[P_THETA_DIVERGE]:
        return X_LOAD
    return -1


@njit(cache=True, inline="always")
def _load_aux(x: Arr, aux: Arr) -> tuple[State, float, float, float, int, bool, int, bool]:
    return (
        (x[0], x[1], x[2], x[3], x[4]),
        aux[A_I2T],
        aux[A_I_HELD],
        aux[A_Z_SAMPLED],
        int(aux[A_TICK]),
        aux[A_CLAMPED] != 0.0,
        int(aux[A_I2T_TICK]),
        aux[A_I2T_CUT] != 0.0,
    )


@njit(cache=True, inline="always")
def _store_aux(
    s: State,
    q: float,
    i_held: float,
    z_s: float,
    tick: int,
    clamped: bool,
    i2t_tick: int,
    cut: bool,
    cur: float,
    x: Arr,
    aux: Arr,
) -> None:
    for r in range(N_STATES):
        x[r] = s[r]
    aux[A_I2T_TICK] = i2t_tick
    aux[A_I2T_CUT] = 1.0 if cut else 0.0
    aux[A_I2T] = q
    aux[A_I_HELD] = i_held
    aux[A_Z_SAMPLED] = z_s
    aux[A_TICK] = tick
    aux[A_CLAMPED] = 1.0 if clamped else 0.0
    aux[A_CURRENT] = cur


@njit(cache=True)
def plant_advance(
    x: Arr,
    aux: Arr,
    P: Params,
    F: Flags,
    mats: Arr,
    n_steps: int,
    omega_d: float,
    power: bool,
    tau_ext: float,
    prescribed: Arr,
    th_h: Arr,
    thd_h: Arr,
    tau_h: Arr,
) -> tuple[int, int, float]:
    """Advance the plant ``n_steps`` fine steps with a constant set-point (in place on x, aux).

    ``prescribed`` holds the output angle at the n_steps + 1 step boundaries (prescribed
    loads; empty otherwise); ``th_h``, ``thd_h``, ``tau_h`` the human trajectory, its velocity
    and active torque at the step mid-points (empty without a human). Returns (state, step,
    limited): the index of a diverged state and the step after which it was found, or
    (−1, n_steps); and the time (s) the current spent at a limit.
    """
    s, q, i_held, z_s, tick, clamped, i2t_tick, cut = _load_aux(x, aux)
    cur = aux[A_CURRENT]
    h = P[P_H]
    limited = 0.0
    for k in range(n_steps):
        slope = 0.0
        if not F[F_DYNAMIC_LOAD] and prescribed.size > 0:
            s = (s[0], s[1], s[2], prescribed[k], s[4])
            slope = (prescribed[k + 1] - prescribed[k]) / h
        ext = tau_ext
        if F[F_HUMAN]:
            ext += P[P_KH] * th_h[k] + P[P_BH] * thd_h[k] + tau_h[k]
        s, q, i_held, z_s, tick, clamped, i2t_tick, cut, cur, lim = plant_step(
            s, q, i_held, z_s, tick, clamped, i2t_tick, cut, mats, omega_d, power, ext, slope, P, F
        )
        limited += lim
        bad = _diverged(s, P)
        if bad >= 0:
            _store_aux(s, q, i_held, z_s, tick, clamped, i2t_tick, cut, cur, x, aux)
            return bad, k + 1, limited
    if not F[F_DYNAMIC_LOAD] and prescribed.size > 0:
        s = (s[0], s[1], s[2], prescribed[n_steps], s[4])
    _store_aux(s, q, i_held, z_s, tick, clamped, i2t_tick, cut, cur, x, aux)
    return -1, n_steps, limited


# ---- PC side --------------------------------------------------------------------------------
# The controller section runs the control objects' own code: the functions below are those of
# kneesea.control, compiled here (registered with numba by kneesea.control.compiled), on the
# numbers the objects export (TorqueLoop.kernel_tables, the estimators' table(), the velocity
# filter's flat form). There is no second implementation of the estimator, the filters, the
# controller or the clamp in this file.

PROG_VELOCITY, PROG_TORQUE, PROG_IMPEDANCE, PROG_POSITION, PROG_POWER_OFF = range(5)
# controller scalars cf
(
    C_GEAR,
    C_CLAMP,
    C_UNIT_GAIN,
    C_CPR_M,
    C_CPR_L,
    C_PHASE_M,
    C_PHASE_L,
    C_QUANT,
    C_DAMPING,
    C_POS_GAIN,
    C_DELAY,
    C_HAS_VFILTER,
    C_N_SUB,
    C_DT,
) = range(14)
N_CF = 14
# output columns (order of kneesea.sim.result.COLUMNS)
(
    O_TIME,
    O_TAU_REF,
    O_TAU_SPRING,
    O_TAU_MEAS,
    O_TAU_FILT,
    O_CMD,
    O_SETPOINT,
    O_OMEGA_M,
    O_CURRENT,
    O_THETA_M,
    O_THETA_L,
    O_OMEGA_L,
    O_OMEGA_L_FILT,
    O_THETA_REF,
    O_DELTA,
    O_DELTA_MEAS,
    O_COUNTS_M,
    O_COUNTS_L,
    O_TAU_HUMAN,
    O_THETA_HUMAN,
    O_LIMITED,
    O_POWER,
) = range(22)
N_OUT = 22
# fine record columns
FO_TIME, FO_OMEGA_M, FO_CURRENT, FO_TAU_SPRING, FO_THETA_M, FO_THETA_L = range(6)
N_FINE_OUT = 6


@njit(cache=True, inline="always")
def _counts(angle: float, cpr: float, phase: float) -> float:
    return math.floor(angle * cpr / (2.0 * math.pi) + phase)


@njit(cache=True)
def run_closed_loop(
    x: Arr,
    aux: Arr,
    P: Params,
    F: Flags,
    mats: Arr,
    prog: int,
    cf: Arr,
    ka: Arr,
    kb: Arr,
    kc: Arr,
    kd: Arr,
    fa: Arr,
    fb: Arr,
    fc: Arr,
    fd: Arr,
    frest: Arr,
    va: Arr,
    vb: Arr,
    vc: Arr,
    vd: Arr,
    vrest: Arr,
    est_lower: Arr,
    est_slope: Arr,
    est_offset: Arr,
    ref0: Arr,
    ref1: Arr,
    stiff: Arr,
    prescribed: Arr,
    th_h: Arr,
    thd_h: Arr,
    tau_h: Arr,
    out: Arr,
    fine: Arr,
) -> tuple[int, int, int]:
    """Run the PC loop and the plant for ``out.shape[0]`` controller samples.

    ``ka``…``kd``, ``fa``…``fd``, ``frest``: the torque loop's controller, filter and the
    filter's rest gain (it starts at rest at the first measured torque) from
    :class:`kneesea.control.torque_loop.TorqueLoopTables`; ``va``…``vd``: the velocity
    filter's flat form and ``vrest`` its rest-state gain (it starts at rest at the first
    measured angle); ``est_*``: the estimator's segments. Returns (status, sample, state):
    status 0 when done, 1 when the state ``state`` diverged in controller period ``sample``.
    """
    n_samples = out.shape[0]
    n_sub = int(cf[C_N_SUB])
    dt = cf[C_DT]
    h = P[P_H]
    nn = P[P_N]
    gear = cf[C_GEAR]
    clamp = cf[C_CLAMP]
    unit_gain = cf[C_UNIT_GAIN]
    cpr_m, cpr_l = cf[C_CPR_M], cf[C_CPR_L]
    phase_m, phase_l = cf[C_PHASE_M], cf[C_PHASE_L]
    quant = cf[C_QUANT] != 0.0
    has_vfilter = cf[C_HAS_VFILTER] != 0.0
    damping = cf[C_DAMPING]
    pos_gain = cf[C_POS_GAIN]
    delay = int(cf[C_DELAY])
    buf = np.zeros(delay + 1)
    nk, nf, nv = kc.size, fc.size, vc.size
    xc, xc_next = np.zeros(nk), np.zeros(nk)
    xf, xf_next = np.zeros(nf), np.zeros(nf)
    xv, xv_next = np.zeros(nv), np.zeros(nv)
    power = prog != PROG_POWER_OFF
    record_fine = fine.shape[0] > 0
    dynamic = F[F_DYNAMIC_LOAD] != 0
    human = F[F_HUMAN] != 0
    has_prescribed = prescribed.size > 0
    two_pi = 2.0 * math.pi
    rad_per_count_m = two_pi / cpr_m
    rad_per_count_l = two_pi / cpr_l
    s, q, i_held, z_s, tick, clamped, i2t_tick, cut = _load_aux(x, aux)
    cur = aux[A_CURRENT]
    fine_k = 0
    t_fine = 0.0
    for k in range(n_samples):
        t = k * dt
        # ---- sensors at t_k
        theta_m = nn * s[X_WHEEL]
        theta_l = s[X_LOAD]
        cm = _counts(theta_m, cpr_m, phase_m)
        cl = _counts(theta_l, cpr_l, phase_l)
        if quant:  # counts × (2π/cpr), as the runtime's SensorEstimator converts them
            meas_m = cm * rad_per_count_m
            meas_l = cl * rad_per_count_l
        else:
            meas_m = theta_m
            meas_l = theta_l
        delta_meas = meas_m / gear - meas_l
        tau_meas = piecewise_linear(est_lower, est_slope, est_offset, delta_meas)
        tau_ref = np.nan
        tau_filt = np.nan
        omega_filt = np.nan
        theta_ref = np.nan
        cmd = 0.0
        # ---- PC program
        if prog == PROG_VELOCITY:
            cmd = ref0[k]
        elif prog == PROG_POSITION:
            theta_ref = ref0[k]
            cmd = nn * pos_gain * (theta_ref - meas_m / nn)
            cmd = min(max(cmd, -clamp), clamp)
        elif prog in (PROG_TORQUE, PROG_IMPEDANCE):
            if prog == PROG_TORQUE:
                tau_ref = ref0[k]
            else:
                theta_ref = ref0[k]
                omega_filt = 0.0
                if has_vfilter:
                    if k == 0:  # at rest at the first angle (the runtime's bumpless start)
                        for i in range(nv):
                            xv[i] = vrest[i] * meas_l
                    omega_filt = step_flat(va, vb, vc, vd, xv, (meas_l,), xv_next)
                    xv, xv_next = xv_next, xv
                tau_ref = stiff[k] * (theta_ref - meas_l) + damping * (ref1[k] - omega_filt)
            if k == 0:  # the filter at rest at the first measured torque (as the runtime)
                for i in range(nf):
                    xf[i] = frest[i] * tau_meas
            cmd, _raw, tau_meas, tau_filt, delta_meas = torque_loop_cycle(
                ka, kb, kc, kd, fa, fb, fc, fd, est_lower, est_slope, est_offset,
                gear, clamp, xc, xf, xc_next, xf_next, tau_ref, meas_m, meas_l,
            )  # fmt: skip
            xc, xc_next = xc_next, xc
            xf, xf_next = xf_next, xf
        # ---- transport delay and the drive's unit reading
        for j in range(delay):
            buf[j] = buf[j + 1]
        buf[delay] = cmd
        setpoint = buf[0] * unit_gain
        # ---- record the sample
        o = out[k]
        o[O_TIME] = t
        o[O_TAU_REF] = tau_ref
        o[O_TAU_SPRING] = spring_torque(s[X_WHEEL] - s[X_LOAD], P, F)
        o[O_TAU_MEAS] = tau_meas
        o[O_TAU_FILT] = tau_filt
        o[O_CMD] = cmd
        o[O_SETPOINT] = setpoint
        o[O_OMEGA_M] = nn * s[X_WHEEL_VEL]
        o[O_CURRENT] = cur if power else 0.0
        o[O_THETA_M] = theta_m
        o[O_THETA_L] = theta_l
        o[O_OMEGA_L] = s[X_LOAD_VEL]
        o[O_OMEGA_L_FILT] = omega_filt
        o[O_THETA_REF] = theta_ref
        o[O_DELTA] = s[X_WHEEL] - s[X_LOAD]
        o[O_DELTA_MEAS] = delta_meas
        o[O_COUNTS_M] = cm
        o[O_COUNTS_L] = cl
        o[O_POWER] = 1.0 if power else 0.0
        j0 = k * n_sub
        if human:
            o[O_THETA_HUMAN] = th_h[j0]
            o[O_TAU_HUMAN] = (
                P[P_KH] * (th_h[j0] - s[X_LOAD]) + P[P_BH] * (thd_h[j0] - s[X_LOAD_VEL]) + tau_h[j0]
            )
        else:
            o[O_THETA_HUMAN] = np.nan
            o[O_TAU_HUMAN] = 0.0
        # ---- plant over the period
        limited = 0.0
        for sub in range(n_sub):
            j = j0 + sub
            slope = 0.0
            if not dynamic and has_prescribed:
                s = (s[0], s[1], s[2], prescribed[j], s[4])
                slope = (prescribed[j + 1] - prescribed[j]) / h
            ext = 0.0
            if human:
                ext = P[P_KH] * th_h[j] + P[P_BH] * thd_h[j] + tau_h[j]
            s, q, i_held, z_s, tick, clamped, i2t_tick, cut, cur, lim = plant_step(
                s,
                q,
                i_held,
                z_s,
                tick,
                clamped,
                i2t_tick,
                cut,
                mats,
                setpoint,
                power,
                ext,
                slope,
                P,
                F,
            )
            limited += lim
            if record_fine:
                t_fine += h
                f = fine[fine_k]
                f[FO_TIME] = t_fine
                f[FO_OMEGA_M] = nn * s[X_WHEEL_VEL]
                f[FO_CURRENT] = cur if power else 0.0
                f[FO_TAU_SPRING] = spring_torque(s[X_WHEEL] - s[X_LOAD], P, F)
                f[FO_THETA_M] = nn * s[X_WHEEL]
                f[FO_THETA_L] = s[X_LOAD]
                fine_k += 1
        if not dynamic and has_prescribed:
            s = (s[0], s[1], s[2], prescribed[j0 + n_sub], s[4])
        o[O_LIMITED] = limited / dt
        bad = _diverged(s, P)
        if bad >= 0:
            _store_aux(s, q, i_held, z_s, tick, clamped, i2t_tick, cut, cur, x, aux)
            return 1, k, bad
    _store_aux(s, q, i_held, z_s, tick, clamped, i2t_tick, cut, cur, x, aux)
    return 0, n_samples, -1


depend_on_sources(run_closed_loop, *CONTROL_SOURCES)
