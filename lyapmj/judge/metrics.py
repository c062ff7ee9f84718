"""Verdicts from a trajectory: does it reach the target, does V decrease, does
every body stay clear of every obstacle, and how far does physics drift from
the kinematic model. Every verdict comes with the number behind it."""

from __future__ import annotations

from collections import namedtuple

import numpy as np

from lyapmj.judge.signals import grip_errors, platform_motion  # noqa: F401

from lyapmj.claims.registry import (ABOUT, AT_LIMIT, at_limit, KEPT, SLIP, TAIL, TIPPED, TOUCH, U_SETTLED, V_RISE_TOL,
                                    least_clearance, run_cut, verdicts)

__all__ = ["SCHEMA_VERSION", "evaluate"]

# The version of metrics.json's layout (and of a sweep's rows, lyapmj.studies.sweep.SCHEMA_VERSION): 2 since the
# claims became a registry and the run's signals named (trajectory.npz).
SCHEMA_VERSION = 2


def _rise(V):
    """V above its running minimum, per sample (0 where V is not finite)."""
    ok = np.isfinite(V)
    run_min = np.minimum.accumulate(np.where(ok, V, np.inf))
    return np.where(ok, V - run_min, 0.0)


def _point(scenario, q, name):
    return scenario.robot.point_path(q, name)


def _contacts(names, intended, t, dist):
    out = []
    for j, name in enumerate(names):
        hit = dist[:, j] < 0
        if hit.any():
            g1, g2 = name.split("|")
            out.append({"geom1": g1, "geom2": g2, "first_time": float(t[np.argmax(hit)]),
                        "max_penetration": float(-dist[:, j].min()), "intended": bool(intended[j])})
    return out


def margin_headroom(traj, names):
    """How near a fixed-step run came to jumping across a barrier: the least
    W_i(t_k) / (W_i(t_k) - W_i(t_k+1)) over the steps that decrease a margin,
    the number of such steps a margin had left. Above 1 no step crossed; a
    barrier thinner than one step's decrease could be jumped. Physics only
    (uniform steps); None where no margin ever decreased."""
    if traj.physics is None or len(traj.W) < 2 or not traj.W.shape[1]:
        return None
    W = traj.W
    drop = W[:-1] - W[1:]
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(drop > 0, W[:-1] / drop, np.inf)
    r[~np.isfinite(W[:-1])] = np.inf
    k, i = np.unravel_index(np.argmin(r), r.shape)
    if not np.isfinite(r[k, i]):
        return None
    return {"steps": float(r[k, i]), "term": names[i], "time": float(traj.t[k]),
            "step_decrease": float(drop[k, i])}


def disturbance_metrics(s, traj) -> dict:
    """What the run met: each disturbance with the seed its draws came from
    (set it as the entry's ``seed`` to replay the run bit for bit), whether
    this engine applied it (the reference: an observation's or an action's;
    forces and pushes need masses), and when the last
    ends. ``applied``: every entry was."""
    seeds = traj.disturbed["seeds"] if traj.disturbed else [None] * len(s.disturbances)
    here = [traj.disturbed is not None and (traj.physics is not None or d.on in ("observation", "action"))
            for d in s.disturbances]
    return {"applied": all(here),
            "entries": [{"on": d.on, "shape": d.shape, "seed": seed, "applied": a}
                        for d, seed, a in zip(s.disturbances, seeds, here)],
            "last_end": traj.disturbed["last_end"] if traj.disturbed else None}


def evaluate(scene, traj, reference=None, duration=None, for_verdicts_only=False) -> dict:
    """The metrics of one run of the scene's scenario, then its verdicts.

    Args:
        scene: the run's Scene (lyapmj.physics).
        traj: the run's Trajectory, either engine's, at its N samples, with
            what the engine measured for the judge (lyapmj.physics.measured:
            its pairs' clearance and its drives' record).
        reference: the kinematic Trajectory to compare a physics run with.
        duration: the span asked for (default: the scenario's); a run that
            ended before it shows no claim judged over the run.
        for_verdicts_only: leave out the parts no verdict reads (how the
            engine tracked the commands, the held body's own tilt), as a
            sweep's row needs only the verdicts and their numbers.

    Returns:
        A JSON-ready dict (``schema_version`` 2): the numbers, each part from
        one function below, and ``verdicts``, claim -> {outcome, margin,
        first violation, share, ...} (docs/metrics.md).
    """
    s = scene.scenario
    completed = traj.left_domain is None and traj.diverged is None and traj.fallback is None
    m = {"schema_version": SCHEMA_VERSION, "scenario": s.name, "variant": s.variant, "reading": s.reading, "side_by_side": s.side_by_side,
         "title": s.title, "source": s.source,
         "claim": " ".join(s.claim.split()), "notes": " ".join(s.notes.split()),
         "engine": traj.engine, "controller": {"kind": s.controller.kind, **s.controller.gains},
         "duration": s.duration if duration is None else duration,
         "time_end": float(traj.t[-1]), "completed": completed, "fallback": traj.fallback}
    if s.changes:
        m["changes"] = dict(s.changes)             # what was set over the scenario file (run --set, a sweep)
    masks = {}
    m.update(target_metrics(s, traj, completed))
    if s.disturbances:
        m["disturbances"] = disturbance_metrics(s, traj)
    m.update(lyapunov_metrics(s, traj, masks))
    m.update(contact_metrics(scene, traj, masks))
    m.update(motion_metrics(s, traj, completed))
    if scene.holds:
        m["holds"] = {h.hold.name: hold_metrics(scene, traj, h, masks) for h in scene.holds}
    if getattr(s.robot, "platform", None):
        m.update(platform_metrics(s, traj, scene, masks))
    if traj.integrator is not None:
        m["integrator"] = dict(traj.integrator)
    if traj.physics is not None and not for_verdicts_only:
        for h in scene.holds:
            m["holds"][h.hold.name]["body_tilt_max"] = held_body_tilt(traj, h)
        m.update(tracking_metrics(s, traj))
        if reference is not None:
            m.update(deviation(s, traj, reference))
    if traj.physics is not None:                # (every physics result names its drive: a sweep's too)
        m["drive"] = drive_metrics(scene, traj, masks)
    if s.claims:
        m["formulas"] = formula_metrics(scene, traj, masks, m["duration"] if run_cut(m) is not None else None)
    traj.violations = masks
    m["violations"] = violation_summary(traj.t, masks)
    m["verdicts"] = verdicts(m)
    return m


def formula_metrics(scene, traj, masks, cut: float | None) -> dict:
    """Each of the scenario's own claims in temporal logic over the run's
    signals (lyapmj.claims.stl): its formula, words and scale, whether it is judged
    along the run, and its truth (1, -1, 0: not shown; None where the run
    has not every signal it reads: a drive's torque in the kinematic
    reference) and robustness at the first sample. ``masks`` gets the
    samples where an ``always`` claim's body fails; ``cut``: where the run
    ended before its duration, that duration."""
    from lyapmj.judge import signals
    from lyapmj.claims import stl
    sig = signals.of_run(scene, traj)
    out = {}
    for c in scene.scenario.claims:
        f = stl.compile(c.formula)
        rec = {"stl": c.formula, "words": c.words.claim, "scale": c.scale, "along": f.along,
               "signals": list(f.signals)}
        missing = [n for n in f.signals if n not in sig]
        if missing:
            out[c.name] = rec | {"truth": None, "robustness": None, "missing": missing}
            continue
        e = stl.evaluate(f, sig, until=None if cut is None else float(traj.t[0]) + cut)
        if e.mask is not None:
            masks[c.name] = e.mask
        out[c.name] = rec | e.record()
    return out


def violation_summary(t, masks) -> dict:
    """Per claim judged along the run: the first sample time it is violated
    (None if never) and the share of samples in violation."""
    out = {}
    for k, x in masks.items():
        n = int(np.count_nonzero(x))
        out[k] = {"first_time": float(t[np.argmax(x)]) if n else None, "fraction": n / len(x)}
    return out


def target_metrics(s, traj, completed) -> dict:
    """How near the controlled point (and every other judged point) ends to
    its target, and when it settled there."""
    t = traj.t
    err = s.target_error(traj.q)
    below = err <= s.tolerance
    # first time after which the error stays under the tolerance
    conv = None
    if below[-1]:
        last_above = np.flatnonzero(~below)
        conv = float(t[last_above[-1] + 1]) if len(last_above) else float(t[0])
    # per attracted point: its distance to its target over every attracted axis
    axes, targets = {}, {}
    for a in s.attract:
        axes.setdefault(a.point, set()).update(a.axes)
        targets.setdefault(a.point, np.array(a.target))
    final_errors = {n: float(np.linalg.norm((_point(s, traj.q[-1], n)[0] - targets[n])[sorted(axes[n])]))
                    for n in axes}
    # points whose targets are claimed but not attracted (arm 2 of chapter 4)
    others = {n: float(np.linalg.norm(_point(s, traj.q[-1], n)[0] - p)) for n, p in s.other_targets.items()}
    final_errors.update(others)
    return {"target": s.target.tolist(), "controlled_point": s.controlled_point, "tolerance": s.tolerance,
            "target_reached": bool(completed and below[-1] and all(e <= s.tolerance for e in others.values())),
            "final_error": float(err[-1]), "final_errors": final_errors, "other_targets": list(others), "convergence_time": conv,
            "claimed_time": s.claimed_time, "final_q": dict(zip(s.robot.coords, map(float, traj.q[-1])))}


def outside_domain(W, V):
    """Per sample: outside D(V) (a margin W_i <= 0, or V not finite)."""
    out = ~np.isfinite(V)
    if W.shape[1]:
        out |= ~np.all(W > 0, axis=1)
    return out


def state_violations(scene, q, W, V, qpos, dist, tilt) -> dict:
    """Which of the claims one state can break (``Claim.one_state``) each
    of N states violates, (N,) bool each, by the tests the verdicts' masks
    use: outside D(V) (W (N, m), V (N,)); a pair not meant to touch
    penetrating (``dist`` (N, pairs): MuJoCo's distances at the full states
    qpos (N, model nq), lyapmj.physics.clearance); a grip (q (N, nq)) beyond
    its hold's tolerance; a free chassis tilted past TIPPED (``tilt`` (N,),
    lyapmj.physics.tilt_of)."""
    q, qpos = np.atleast_2d(q), np.atleast_2d(qpos)
    out = {"completed": outside_domain(np.atleast_2d(W), np.atleast_1d(V)),
           "contact_free": collides(np.atleast_2d(dist), scene.intended)}
    held = np.zeros(len(q), bool)
    for hb in scene.holds:
        held |= grip_lost(grip_errors(scene, hb, q, qpos), hb.hold)
    out["holds_object"] = held
    out["stays_upright"] = np.atleast_1d(tilt) > TIPPED
    return out


def lyapunov_metrics(s, traj, masks=None) -> dict:
    """V along the run, how the run ended, and the margins of D(V). ``masks``
    gets the samples outside D(V) and those where V rose."""
    masks = {} if masks is None else masks
    finite_W = np.where(np.isfinite(traj.W), traj.W, np.inf)
    end = next((e["time"] for e in (traj.fallback, traj.left_domain, traj.diverged) if e is not None), None)
    # at and after the time it left D(V) or diverged: the reference stops on
    # the boundary, where W_i is 0 only up to its event's tolerance
    masks["completed"] = outside_domain(traj.W, traj.V)
    if end is not None:
        masks["completed"] |= traj.t >= end
    rise = _rise(traj.V)
    if traj.fallback is not None:              # V is the controller's: judged over its own run, to the exit
        rise = np.where(traj.t <= traj.fallback["time"], rise, 0.0)
    # a rise above the running minimum beyond round-off (V_RISE_TOL of V(0))
    masks["V_non_increasing"] = rise > V_RISE_TOL * max(abs(float(traj.V[0])), 1.0)
    return {"V_initial": float(traj.V[0]), "V_final": float(traj.V[np.isfinite(traj.V)][-1]),
            "V_monotone": not masks["V_non_increasing"].any(),
            "V_max_increase": float(rise.max()), "left_domain": traj.left_domain, "diverged": traj.diverged,
            "min_margin": {n: float(finite_W[:, i].min()) for i, n in enumerate(s.potential.names)},
            "margin_headroom": margin_headroom(traj, s.potential.names)}


def collides(dist, intended):
    """Per sample: some pair not meant to touch penetrates (signed distance < 0)."""
    return np.any(dist[:, ~intended] < 0, axis=1)


def contact_metrics(scene, traj, masks=None) -> dict:
    """MuJoCo's signed distance of every judged pair along the run (either
    engine), the contacts, and how the intended ones were kept. ``masks``
    gets the samples with a collision and those where an intended contact
    is open."""
    masks = {} if masks is None else masks
    dist = traj.clearance
    if dist is None:
        raise ValueError("metrics: the trajectory has no clearance; the engine measures it "
                         "(lyapmj.physics.measured) before the judge reads it")
    contacts = _contacts(scene.pair_names, scene.intended, traj.t, dist)
    masks["contact_free"] = collides(dist, scene.intended)
    if scene.intended.any():
        masks["keeps_intended_contact"] = np.any(dist[:, scene.intended] > TOUCH, axis=1)
    return {"min_clearance": {n: float(dist[:, j].min()) for j, n in enumerate(scene.pair_names)},
            "contact_free": not masks["contact_free"].any(), "contacts": contacts,
            # For a contact the scenario intends (the tip on the wall of Table 2.3):
            # how far the pair ever separates, and for what share of the run it touches.
            "intended_contacts": {n: {"max_gap": float(dist[:, j].max()),
                                      "touching_fraction": float(np.mean(dist[:, j] <= TOUCH))}
                                  for j, n in enumerate(scene.pair_names) if scene.intended[j]}}


def motion_metrics(s, traj, completed) -> dict:
    """Peak rates and accelerations, and whether the controls settled (u -> 0)."""
    t, ph = traj.t, traj.physics
    # where there is no realised value (the last sample, an internal velocity) the command stands
    accel = traj.u if ph is None else np.where(np.isfinite(ph.a_real), ph.a_real, traj.u)
    tail = t >= t[-1] - TAIL * (t[-1] - t[0]) if len(t) > 1 else np.ones(1, bool)
    names = s.robot.velocities
    return {"peak_speed": {n: float(np.max(np.abs(traj.v[:, i]))) for i, n in enumerate(names)},
            "peak_accel": {n: float(np.max(np.abs(accel[:, i]))) for i, n in enumerate(names)},
            "u_tail_max": float(np.max(np.abs(traj.u[tail]))), "u_peak": float(np.max(np.abs(traj.u))),
            "u_converged": bool(completed and np.max(np.abs(traj.u[tail])) <= U_SETTLED * np.max(np.abs(traj.u))),
            "samples": int(len(t))}


def _accel_tracking(traj):
    """(the measured velocities' columns, the samples where every one of them
    has a realised acceleration, the RMS of a_real - u over them, the RMS of
    u): velocities kept inside the controller have no realised acceleration."""
    ph = traj.physics
    cols = np.isfinite(ph.a_real).any(axis=0)
    a, u = ph.a_real[:, cols], traj.u[:, cols]
    ok = np.all(np.isfinite(a), axis=1) & cols.any()
    num = float(np.sqrt(np.mean((a[ok] - u[ok]) ** 2))) if ok.any() else float("nan")
    den = float(np.sqrt(np.mean(u[ok] ** 2))) if ok.any() else float("nan")
    return cols, ok, num, den


def held_body_tilt(traj, h) -> float:
    """The held body itself, as MuJoCo moved it: its yaw against the offset's direction, at most."""
    yaw = traj.physics.qpos[:, h.qadr[2]] - np.arctan2(h.hold.offset[1], h.hold.offset[0])
    return float(np.max(np.abs(np.angle(np.exp(1j * yaw)))))


def tracking_metrics(s, traj) -> dict:
    """How the realised accelerations followed the commands, and what the
    engine itself did (closed chains, actuators). Physics only.

    Velocities kept inside the controller (the planar base's) have no
    realised acceleration: tracking is judged on the measured ones."""
    ph = traj.physics
    cols, ok, num, den = _accel_tracking(traj)
    names = [n for n, c in zip(s.robot.velocities, cols) if c]
    a, u = ph.a_real[:, cols], traj.u[:, cols]
    m = {"accel_tracking_error": num / den if den > 0 else num, "accel_tracking_rms": num,
         # per coordinate: a blocked body (the circle against the roof) shows apart
         "accel_tracking_error_per_coordinate": {
             n: float(np.sqrt(np.mean((a[ok, i] - u[ok, i]) ** 2) / max(np.mean(u[ok, i] ** 2), 1e-300)))
             for i, n in enumerate(names)} if ok.any() else {},
         "peak_accel_commanded": {n: float(np.max(np.abs(traj.u[:, i]))) for i, n in enumerate(s.robot.velocities)},
         "timestep": ph.timestep, "constraint_force_max": float(np.max(ph.equality_force)),
         "equality_violation_max": float(np.max(ph.equality_violation))}
    m.update(actuator_power(s, traj))
    m["integrator"] = ph.integrator
    return m


def drive_metrics(scene, traj, masks=None) -> dict:
    """What the run asked of its drives (docs/drives.md): the drive's kind
    and, per measured velocity's actuator, the force the joint got (N m or
    N, the actuator's own, not per unit of v; lyapmj.physics.drive.delivered_forces) at its
    peak, RMS and 99th percentile, the share of steps at its force limit and
    with its set point at its speed limit (None where the model has none),
    and the work it did and the energy it gave (its positive work);
    ``accel_tracking_error``: the realised accelerations against u,
    relative. The limits are the declared ones (an ideal drive's are its
    catalogue model's, judged, not enforced), and what the run asked of them:
    ``demand`` (``_demand``). ``masks`` gets ``within_drive_limits``: the
    samples whose step asked more than a limit gives, or from which the RMS
    force so far is above the continuous rating."""
    s, m, ph = scene.scenario, scene.model, traj.physics
    out, beyond = {}, np.zeros(len(traj.t), bool)
    for e in drive_demands(scene, traj):
        over = e.over
        if e.spec.torque_continuous is not None:   # (the RMS so far above the rating: from there on)
            over = over | (np.sqrt(np.cumsum(np.nan_to_num(e.tau) ** 2) / np.arange(1, len(e.tau) + 1))
                           > e.spec.torque_continuous)
        beyond[:-1] |= over
        ok = np.isfinite(e.tau) & np.isfinite(e.rate)
        tau, act, rate, clamped, ask, ratio = (x[ok] for x in (e.tau, e.act, e.rate, e.clamped, e.ask, e.ratio))
        power = tau * rate
        out[e.name] = {
            "torque_peak": float(np.max(np.abs(tau))) if len(tau) else None,
            "torque_rms": float(np.sqrt(np.mean(tau ** 2))) if len(tau) else None,
            "torque_p99": float(np.percentile(np.abs(tau), 99)) if len(tau) else None,
            "torque_limit": e.force, "torque_continuous": e.spec.torque_continuous, "speed_limit": e.speed,
            "limits_enforced": _enforced(m, e.actuator, e.spec),
            "model": e.spec.model,
            "demand": {"torque_peak": float(np.max(np.abs(ask))) if len(ask) else None,
                       "speed_peak": float(np.max(np.maximum(np.abs(act), np.abs(rate)))) if len(act) else None,
                       "torque_ratio": float(np.max(ratio)) if e.force is not None and len(ratio) else None},
            "saturated_fraction": float(np.mean(clamped)) if (m.actuator_forcelimited[e.actuator] == 1
                                                              or e.spec.kind == "dcmotor") and len(tau) else None,
            "speed_saturated_fraction": float(np.mean(at_limit(act, e.speed))) if e.speed and e.spec.kind == "servo"
            and len(act) else None,
            "work": float(power.sum() * ph.timestep), "energy": float(np.clip(power, 0, None).sum() * ph.timestep)}
    if masks is not None and any(e["torque_limit"] or e["speed_limit"] or e["torque_continuous"]
                                 for e in out.values()):
        masks["within_drive_limits"] = beyond
    _, _, num, den = _accel_tracking(traj)
    return {"kind": s.physics.drive.kind, "accel_tracking_error": num / den if den > 0 else num, "actuators": out}


# What one actuator the loop drives did over a run's steps (``drive_demands``):
# its velocity's name and drive, the force the joint got, its set point and
# rate, where it was clamped, its force and speed ranges, what each step
# asked, where that was beyond a limit and how far (``_demand``).
Demand = namedtuple("Demand", "name actuator spec tau act rate clamped force speed ask over ratio")


def drive_demands(scene, traj) -> list:
    """A ``Demand`` per measured velocity's actuator, from what the engine
    recorded its drives did (``PhysicsRecord.drive``)."""
    m, s, vm = scene.model, scene.scenario, scene.velocities
    rec = traj.physics.drive
    if rec is None:
        raise ValueError("metrics: the physics record says nothing of its drives; the engine records it "
                         "(lyapmj.physics.measured) before the judge reads it")
    got = [(i, a, s.physics.drive.of(s.robot.velocities[i]), rec.tau[r], rec.act[r], rec.rate[r], rec.clamped[r])
           for r, (i, a) in enumerate(zip(vm.meas_idx, vm.act_meas))]
    needed = rec.needed
    out = []
    for r, (i, a, spec, tau, act, rate, clamp) in enumerate(got):
        force, speed = _limits(m, a, spec)
        ask, over, ratio = _demand(m, a, traj, i, vm.scale[i], (tau, act, rate, clamp), force, speed, spec,
                                   None if needed is None else needed[r])
        out.append(Demand(s.robot.velocities[i], a, spec, tau, act, rate, clamp, force, speed, ask, over, ratio))
    return out


def _enforced(m, a, spec) -> str:
    """Which of its limits the engine enforced on actuator a."""
    if spec.kind == "dcmotor":
        return "its torque-speed curve"
    force = m.actuator_forcelimited[a] == 1 and spec.kind != "ideal"
    speed = m.actuator_actlimited[a] == 1 and spec.kind == "servo"
    return {(True, True): "force and speed", (True, False): "force", (False, True): "speed"}.get((force, speed), "none")


def _limits(m, a, spec):
    """Actuator a's force and speed ranges ([lo, hi] or None): the model's
    where its drive enforces them, else the declared ones (an ideal drive's
    catalogue model), judged only."""
    if spec.kind == "servo":
        force = [float(x) for x in m.actuator_forcerange[a]] if m.actuator_forcelimited[a] == 1 else None
        speed = [float(x) for x in m.actuator_actrange[a]] if m.actuator_actlimited[a] == 1 else None
        return force, speed
    if spec.kind == "torque":                     # (its force limit enforced, its speed judged)
        force = [float(x) for x in m.actuator_forcerange[a]] if m.actuator_forcelimited[a] == 1 else None
        return force, [-spec.speed_limit, spec.speed_limit] if spec.speed_limit else None
    return ([-spec.torque_limit, spec.torque_limit] if spec.torque_limit else None,
            [-spec.speed_limit, spec.speed_limit] if spec.speed_limit else None)


def _demand(m, a, traj, i, scale, got, force, speed, spec, needed):
    """What each step asked of actuator a, where that was beyond its limits,
    and how far (the ask over what the drive gives at that step, each
    direction its own limit). The force the joint got; where the engine
    clamped it, the joint force u needed (``needed``: M u + bias - passive,
    lyapmj.physics.drive.needed_forces, where u names every dof), else the
    servo's own unclamped explicit force g act_{k+1} + b qdot_k: a step at
    its limit asked more than the drive gives. The velocity set point or the
    joint's rate at or beyond the speed limit. A dcmotor gives at most its
    stall torque less its back-EMF's share, tau_stall (1 - w / w_nl) in the
    direction of w. A drive at its limit is not within it: touching is not
    holding. ``got``: the drive record's (tau, act, rate, clamped) of a;
    ``needed``: the joint force u needed at each step (NaN where not
    computed), or None (a computed drive always has it)."""
    tau, act, rate, clamped = got
    if needed is not None:                        # (the joint force u needed where the drive was clamped)
        ask = np.where(clamped, needed, tau)
    else:                                         # (the servo's own unclamped explicit force)
        g, b = m.actuator_gainprm[a, 0], m.actuator_biasprm[a, 2]
        ask = np.where(clamped, g * act + b * traj.v[:-1, i] / scale, tau)
    over = np.zeros(len(ask), bool)
    ratio = np.zeros(len(ask))
    if force is not None:
        lo, hi = force
        gives = np.where(ask >= 0, hi, -lo)
        if spec.kind == "dcmotor":
            w = traj.v[:-1, i] / scale
            gives = np.clip(spec.torque_limit * (1.0 - np.sign(ask) * w / spec.speed_limit), 0.0, None)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(gives > 0, np.abs(ask) / gives, np.where(ask == 0, 0.0, np.inf))
        over |= clamped | (ratio >= 1.0 - AT_LIMIT)
    if speed is not None:
        over |= at_limit(act, speed) | at_limit(rate, speed)
    return ask, over & np.isfinite(ask), ratio


def judge_reference(s, ref, m: dict, opinion) -> dict:
    """m, the reference run's metrics, with what its second look found
    (lyapmj.reference.integrate.second_look: None where it needed none):
    whether the two integrations agree (reference_check) and, where they do
    not, why in numbers: how far apart their paths went, the law's switches
    and the margin left unresolved."""
    check = reference_check(s, ref, m, opinion.other, opinion.why) if opinion else None
    if check and not check["agree"]:
        check["paths_apart"] = paths_apart(ref, *opinion.other["path"], opinion.other["rtol"], opinion.other["atol"])
        check["law_switches"] = opinion.switches
        check["margin_unresolved"] = opinion.unresolved
    return with_reference_check(m, check)


def with_reference_check(m: dict, check: dict | None) -> dict:
    """m with the second opinion on its reference (``reference_check``), its
    verdicts decided again: where the integrators disagree they are undecided."""
    m["reference_check"] = check
    m["verdicts"] = verdicts(m)
    return m


def platform_metrics(s, traj, scene, masks=None) -> dict:
    """How a wheeled platform moves against its kinematic model: the velocity of
    its reference point G in its own frame, as the engine moved it, against
    what the velocity coordinates say through A(q) (which has no lateral part):

    * lateral slip: G's velocity across the heading (the no-side-slip
      constraint (5.1), (6.1) says 0);
    * longitudinal slip: G's velocity along the heading minus the one its
      wheel speeds give (wheels spinning or skidding);
    * turning slip: the heading rate minus the one the model gives;
    * tilt: the chassis's z axis from the vertical (0 where the model has no
      tilting joint: the planar base, the kinematic reference).

    The kinematic reference moves exactly by A(q) v, so its slips are 0 up to
    round-off; physics shows what the servos, wheels and floor make of it."""
    masks = {} if masks is None else masks
    ph = traj.physics
    lateral, longitudinal, turning, speed, tilt = platform_motion(s, traj)
    ix, iy, _ = (s.robot.coords.index(c) for c in s.robot.platform)
    step = np.linalg.norm(np.diff(traj.q[:, [ix, iy]], axis=0), axis=1)

    def peak(x):
        x = x[np.isfinite(x)]
        return float(np.max(np.abs(x))) if len(x) else 0.0

    masks["no_side_slip"] = np.abs(np.nan_to_num(lateral)) > SLIP * max(peak(speed), 1e-300)
    can_tilt = bool(ph is not None and scene.coords.is_free())
    if can_tilt:
        masks["stays_upright"] = tilt > TIPPED
    out = {"lateral_slip_max": peak(lateral), "longitudinal_slip_max": peak(longitudinal),
           "turning_slip_max": peak(turning), "platform_tilt_max": peak(tilt),
           "platform_can_tilt": can_tilt,
           "platform_tipped": bool(peak(tilt) > TIPPED),
           "platform_speed_max": peak(speed),
           "platform_travel": float(step.sum())}
    if out["platform_tipped"]:
        out["platform_tipped_time"] = float(traj.t[np.argmax(tilt > TIPPED)])
    return out


def grip_lost(err, hold):
    """Per sample: some grip of ``hold`` beyond its tolerance (``err`` from ``grip_errors``)."""
    return np.any(err > hold.tolerance, axis=1)


def hold_metrics(scene, traj, hb, masks=None) -> dict:
    """Whether the object is held: each grip's distance from where it holds
    the object (``grip_errors``) against the hold's tolerance, the worst
    grip, when it first went beyond and for what share of the run; MuJoCo's
    own equality violation beside it (physics). And how far the two points
    leave the rigid object they hold: the residual ``|p2 - p1 - offset|``, the
    length error and the tilt of p1 -> p2 against the offset's direction
    (rad). ``masks`` gets the samples where a grip is beyond the tolerance."""
    masks = {} if masks is None else masks
    s, h = scene.scenario, hb.hold
    err = grip_errors(scene, hb, traj.q, scene.qpos_along(traj))
    beyond = grip_lost(err, h)
    masks["holds_object"] = masks["holds_object"] | beyond if "holds_object" in masks else beyond
    worst = int(np.argmax(err.max(axis=0)))
    p1, p2 = _point(s, traj.q, h.points[0]), _point(s, traj.q, h.points[1])
    off = np.asarray(h.offset)
    rel = p2 - p1
    tilt = np.angle(np.exp(1j * (np.arctan2(rel[:, 1], rel[:, 0]) - np.arctan2(off[1], off[0]))))
    out = {"tolerance": h.tolerance, "worst_grip": h.points[worst], "grip_error_max": float(err.max()),
           "grip_errors_max": {p: float(e) for p, e in zip(h.points, err.max(axis=0))},
           "beyond_from": float(traj.t[np.argmax(beyond)]) if beyond.any() else None,
           "beyond_fraction": float(np.mean(beyond)),
           "residual_max": float(np.max(np.linalg.norm(rel - off, axis=1))),
           "length_error_max": float(np.max(np.abs(np.linalg.norm(rel, axis=1) - np.linalg.norm(off)))),
           "tilt_max": float(np.max(np.abs(tilt))),
           "residual_final": float(np.linalg.norm(rel[-1] - off))}
    if traj.physics is not None:
        out["equality_violation_max"] = float(np.max(traj.physics.equality_violation))
    return out


def actuator_power(s, traj) -> dict:
    """Mechanical power tau . v of each robot part's actuators; parts that push
    against each other show as one doing positive work while the other does
    negative work on the same motion."""
    tau, v, dt = traj.physics.actuator_force, traj.v, traj.physics.timestep
    parts = getattr(s.robot, "velocity_parts", [(getattr(s.robot, "label", "robot"), slice(None))])
    power = {label: (tau[:, sl] * v[:, sl]).sum(axis=1) for label, sl in parts}
    out = {"actuator_work": {k: float(p.sum() * dt) for k, p in power.items()},
           "actuator_peak_power": {k: float(np.max(np.abs(p))) for k, p in power.items()}}
    if len(power) == 2:
        a, b = power.values()
        big = (np.abs(a) > 1e-3 * max(np.abs(a).max(), 1e-300)) & (np.abs(b) > 1e-3 * max(np.abs(b).max(), 1e-300))
        out["actuators_opposed_fraction"] = float(np.mean(big & (np.sign(a) != np.sign(b))))
    return out


def deviation(scenario, traj, reference) -> dict:
    """Physics against the kinematic reference at the physics sample times, over
    the span both cover (the reference is interpolated linearly in q)."""
    span = traj.t <= reference.t[-1] + 1e-9          # d.time accumulates round-off
    t = traj.t[span]
    qk = np.stack([np.interp(t, reference.t, reference.q[:, i]) for i in range(reference.q.shape[1])], axis=1)
    pp = _point(scenario, traj.q[span], scenario.controlled_point)
    pk = _point(scenario, qk, scenario.controlled_point)
    d = np.linalg.norm(pp - pk, axis=1)
    return {
        "max_deviation_from_kinematic": float(d.max()),
        "final_deviation_from_kinematic": float(d[-1]),
        "max_deviation_q": dict(zip(scenario.robot.coords,
                                    map(float, np.max(np.abs(traj.q[span] - qk), axis=0)))),
        "deviation_compared_until": float(t[-1]),
    }


def paths_apart(traj, t, q, rtol, atol) -> dict | None:
    """How far another integration's q (at times t) lies from the
    reference's at the times both recorded, in units of the step's error
    tolerance ``atol + rtol |q_r|``, coordinate by coordinate: the most, when,
    and the last time both recorded; None where they share no time."""
    _, mine, at = np.intersect1d(traj.t, t, assume_unique=False, return_indices=True)
    if not len(at):
        return None
    qr = traj.q[mine]
    with np.errstate(invalid="ignore"):
        ratio = np.max(np.abs(q[at] - qr) / (atol + rtol * np.abs(qr)), axis=1)
    worst = np.where(np.isnan(ratio), np.inf, ratio)          # a state one of them has not finite: apart
    k = int(np.argmax(worst))
    return {"most": float(worst[k]), "at": float(t[at][k]), "until": float(t[at][-1])}


def reference_check(s, traj, m, other: dict, why: list[str]) -> dict:
    """Whether a second, independent integration of the same flow
    (kinematic.second_opinion) tells the same story as the reference: the
    same end (both complete, both leave D(V) by the same term, or both end
    where the system does, neither integrator giving up: where the law is
    not defined or the solution is not finite, within 1 % of the duration),
    the same side of the tolerance, and final controlled points within a
    tenth of the tolerance of each other."""
    q = np.asarray(other["final_q"])[None]
    p_other = _point(s, q, s.controlled_point)[0]
    p_ref = _point(s, traj.q[-1:], s.controlled_point)[0]
    err_other = float(np.linalg.norm(p_other - s.target))
    ld, lo = traj.left_domain, other["left_domain"]
    T = m["duration"]
    dv, do = traj.diverged, other.get("diverged")
    same_end = ((m["completed"] and other["status"] == "completed")
                or (ld is not None and lo is not None and ld["term"] == lo["term"]
                    and abs(ld["time"] - lo["time"]) <= 0.01 * T)
                or (dv is not None and not dv.get("gave_up") and do is not None
                    and abs(dv["time"] - do["time"]) <= 0.01 * T))
    same_side = (m["final_error"] <= s.tolerance) == (err_other <= s.tolerance)
    gap = float(np.linalg.norm(p_other - p_ref))
    agree = bool(same_end and same_side and gap <= 0.1 * s.tolerance)
    return {"why": why, "agree": agree, "method": other["method"], "status": other["status"],
            "end_time": other["end_time"], "final_error": err_other, "final_point_gap": gap,
            "final_q": dict(zip(s.robot.coords, other["final_q"])),
            "final_v": dict(zip(s.robot.velocities, other["final_v"])),
            "min_margin": other["min_margin"], "left_domain": lo,
            "steps": other["steps"], "rhs_evaluations": other["rhs_evaluations"]}
