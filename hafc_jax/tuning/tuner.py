"""``tune``: chosen run parameters in log/linear coordinates with bounds, several starts as one
batch, constraints by a trust-region SQP (``method = "sqp"``, the default: ``sqp.py``), or optax
on an augmented Lagrangian (or a quadratic penalty).

- ``scan = m`` (optional): an initial design of ``m^n`` forward runs, one batch, chooses the
  starts (``scan_starts``); its cost is that of ``m^n`` forward runs.
- Stopping: after ``steps``; with ``patience > 0`` when the best feasible J has not improved by
  more than ``tol`` (relative) for ``patience`` iterations; with ``sqp`` also when every start is
  feasible and its quadratic model predicts less than ``tol`` in ln J (or its trust radius fell
  below ``trust_min``): converged, no further call.

Per iteration, one batched call of the cached gradient function (``gradient.py``) gives, for
every start, the objective J and the constrained quantities with their Jacobians. With
``log_objective`` the descent is on ``f = ln J``. Each constraint is normalised to its limit,
``g = 1 - q/limit`` (a minimum) or ``q/limit - 1`` (a maximum), feasible when ``g <= 0``.

- ``augmented_lagrangian`` (Powell-Hestenes-Rockafellar for inequalities): the
  optimiser descends ``L = f + sum_j [ (rho/2) max(0, g_j + l_j/rho)^2 - l_j^2/(2 rho) ]``;
  every ``multiplier_every`` steps ``l_j <- max(0, l_j + rho g_j)`` per start. At a constrained
  optimum the multiplier converges and the constraint holds with equality, without rho -> inf.
- ``penalty``: the same with ``l_j = 0`` (a quadratic penalty; slightly infeasible optima).
- the optimiser works on box-normalised coordinates ``u = (x - lo)/(hi - lo)`` in [0, 1]
  (``learning_rate`` is a fraction of the box per step, the same for every parameter);
  bounds by projection: after every update x is clipped to the box.
- a diverged iterate (status != 0; its objective carries the divergence penalty, its
  gradient the barrier, and the predicted margin of a frozen run means little): the optimiser
  step is not taken; the start retreats half-way to its last ok iterate (to the lower corner
  of the box, the smallest learning rates, if it has none) and its optimiser state is kept.
  Diverged iterates are recorded and never feasible.

The best feasible point is the lowest J over every ok, feasible iterate of every start; it is
checked (``check``) by simulation: the analysis' predicted margins from the undelayed run's
PE levels (``analysis.analyze_batch``, the NumPy path), and the delay margin found by
simulation (``closed_loop.divergence``): a bisection from a wide bracket, a scan of delays up to
twice the limit (one batch; right where the simulated margin is not monotone in the delay), and
one run at the constraint's delay.
"""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .. import parameters as pnames
from ..closed_loop import (
    ConfigError,
    check_precision,
    default_params,
    divergence,
    inputs,
    load_config,
    simulate_batch,
    stack_params,
)
from ..closed_loop import structure as structure_of
from ..host_arrays import device_array
from . import closed_loop
from . import scenarios as robust
from .gradient import gradient_function, params_of, to_coords
from .objective import MARGIN_AXES, objective_value
from .spec import TuneSpec, constraint_quantity, violation

AXIS_Q = 1
CHECK_SCAN = 20  # the check scans delays 0.1, 0.2, ..., 2.0 x the limit (one batch)
VERIFY_SCAN = 10  # verify runs delays 0.1, 0.2, ..., 1.0 x the limit (one batch)
# the delay-margin constraints verify raises together (pitch first: its limit is the bracket's)
DELAY_LIMITS = ("min_delay_margin_s", "min_delay_margin_p_s", "min_delay_margin_r_s")


def watched_axes(spec: TuneSpec) -> tuple[int, ...]:
    """The axes whose rate error the checks by simulation watch (``closed_loop.divergence.
    diverged``): pitch, and roll (yaw) where a roll (yaw) margin is constrained; all three with
    the closed-loop predictor (its margin is one delay on all surfaces)."""
    c = spec.tune.constraints
    if spec.tune.predictor == "closed_loop":  # one delay on all surfaces: every axis
        return (0, 1, 2)
    return tuple(a for a, on in ((0, "min_delay_margin_p_s" in c or "min_phase_margin_p_deg" in c),
                                 (1, True),
                                 (2, "min_delay_margin_r_s" in c or "min_phase_margin_r_deg" in c))
                 if on)  # fmt: skip


def config_of(spec: TuneSpec, extra: dict | None = None):
    return load_config(spec.base, {**spec.overrides, **(extra or {})})


def bounds_in_coords(spec: TuneSpec) -> tuple[np.ndarray, np.ndarray]:
    lo = np.array([p.bounds[0] for p in spec.tune.parameters.values()])
    hi = np.array([p.bounds[1] for p in spec.tune.parameters.values()])
    return to_coords(lo, spec.coords), to_coords(hi, spec.coords)


def start_points(spec: TuneSpec) -> np.ndarray:
    """``(N, n)`` starts in coordinates: the spec's lists, else uniform in the box (seed)."""
    ps = spec.tune.parameters.values()
    if any(p.start for p in ps):
        lo, hi = bounds_in_coords(spec)
        n = max(len(p.start) for p in ps)
        cols = []
        for i, p in enumerate(ps):
            if p.start:
                cols.append(to_coords(np.array(p.start)[:, None], (p.coords,))[:, 0])
            else:
                cols.append(np.full(n, 0.5 * (lo[i] + hi[i])))
        return np.stack(cols, -1)
    lo, hi = bounds_in_coords(spec)
    rng = np.random.default_rng(spec.tune.seed)
    return lo + (hi - lo) * rng.uniform(size=(spec.tune.starts, len(lo)))


def _optimizer(spec: TuneSpec):
    import optax

    t = spec.tune
    lr = t.learning_rate
    if t.schedule == "cosine":
        lr = optax.cosine_decay_schedule(t.learning_rate, t.steps, alpha=t.final_fraction)
    opt = getattr(optax, t.optimizer)(lr)
    if t.clip > 0:
        opt = optax.chain(optax.clip_by_global_norm(t.clip), opt)
    return opt


def normalised_constraints(
    spec: TuneSpec, values: np.ndarray, limits: dict | None = None
) -> tuple[np.ndarray, list]:
    """``g (N, c)`` from the quantities ``values (N, k)`` (columns in ``spec.quantities()``),
    and the index of each constraint's quantity; ``limits``: the limits in use (default the
    spec's; ``verify`` tightens them)."""
    qs = spec.quantities()
    g, idx = [], []
    for name, lim in (limits or spec.tune.constraints).items():
        q, sense = constraint_quantity(name, spec.tune.predictor)
        i = qs.index(q)
        g.append(violation(values[..., i], lim, sense))
        idx.append((i, -1.0 / lim if sense == "min" else 1.0 / lim))
    n = values.shape[:-1]
    return (np.stack(g, -1) if g else np.zeros(n + (0,))), idx


def run_rows(cfg, n: int, over: dict | None = None):
    """``n`` rows of the config's run parameters (``over``: per-row overrides, ``(n,)``), built
    as one batch (not one ``default_params`` per row)."""
    run = default_params(cfg, **(over or {}))
    # broadcast in NumPy (exact; no small JAX program compiled per shape), then one transfer
    return run._replace(**{k: device_array(np.broadcast_to(np.asarray(v), (n,)))
                           for k, v in run._asdict().items()})  # fmt: skip


def _run_batch(spec: TuneSpec, cfg, n: int, over: dict | None = None):
    """``run_rows`` and their host-side inputs (``closed_loop.inputs``: tables, trims)."""
    run = run_rows(cfg, n, over)
    tables, vectors, cn = inputs(cfg, run)
    return run, tables, vectors, cn


def scenarios_of(spec: TuneSpec, cfg=None) -> robust.Scenarios | None:
    """The spec's scenarios that trim (``tuning.scenarios.prepare``), None without a set; a set
    where none trims is a one-line ConfigError."""
    if spec.scenarios is None:
        return None
    cfg = cfg or config_of(spec)

    def trimmed(over):
        n = len(next(iter(over.values())))
        return np.asarray(_run_batch(spec, cfg, n, over)[3].converged)

    try:
        return robust.prepare(spec.scenarios, trimmed)
    except ValueError as exc:
        raise ConfigError(f"[scenarios]: {exc}") from None


def reduce_scenarios(spec: TuneSpec, scen, vals, jac, status):
    """Per start from per row (starts x scenarios, point-major): the reduced objective in column
    0 and the worst of every other quantity (``tuning/scenarios.py``), the objective's
    Jacobian, the worst status, and the per-scenario values ``(N, S, k)``, statuses ``(N, S)``
    and Jacobians ``(N, S, k, n)``."""
    n_s = scen.size
    vs = vals.reshape(-1, n_s, vals.shape[-1])
    js = jac.reshape(-1, n_s, *jac.shape[1:])
    ss = status.reshape(-1, n_s)
    t = spec.tune
    R, dR = robust.reduction_weights(vs[..., 0], scen.weights, t.reduce, t.temperature,
                                     t.cvar_level)  # fmt: skip
    worst = robust.worst_quantities(spec.quantities(), vs)
    worst[:, 0] = R
    dJ = np.einsum("ns,nsp->np", dR, js[:, :, 0, :])
    return worst, dJ, ss.max(-1), vs, ss, js


def scan_starts(spec: TuneSpec, scen=None) -> tuple[np.ndarray, dict]:
    """The initial design (``[tune] scan = m``): ``m^n`` forward runs at the centres of an
    ``m x ... x m`` partition of the box, one batch, with the spec's quantities by the NumPy
    analysis. The ``starts`` starts alternate the lowest-objective feasible points and the
    lowest-objective infeasible (ok) points: with the constraint active at the optimum, the
    optimum lies between the two sides. Returns the starts ``(N, n)`` in coordinates and the
    scan (``points`` (M, n) coordinates, ``objective``, ``feasible``, ``status``, ``runs``)."""
    lo, hi = bounds_in_coords(spec)
    m, n = spec.tune.scan, len(lo)
    c = (np.arange(m) + 0.5) / m
    u = np.stack(np.meshgrid(*([c] * n), indexing="ij"), -1).reshape(-1, n)
    xs = lo + (hi - lo) * u
    p = params_of(xs, spec.coords)
    res = grid_values(spec, {k: p[:, i] for i, k in enumerate(spec.names)}, len(xs), scen)
    ok = res["status"] == 0
    J = res["objective"]
    feas = np.flatnonzero(res["feasible"])
    infeas = np.flatnonzero(ok & ~res["feasible"])
    feas, infeas = feas[np.argsort(J[feas])], infeas[np.argsort(J[infeas])]
    order = []
    for k in range(max(len(feas), len(infeas))):
        order += [int(v[k]) for v in (feas, infeas) if k < len(v)]
    order += [i for i in range(len(xs)) if i not in order]  # diverged ones last
    idx = np.array(order[: spec.tune.starts])
    scan = {"points": xs, "objective": J, "feasible": res["feasible"], "status": res["status"],
            "runs": len(xs), "seconds": res["seconds"], "chosen": idx}  # fmt: skip
    return xs[idx], scan


class _Search:
    """One tune call's evaluations and their record: the cached gradient function and its fixed
    arguments, the limits in use (``verify`` moves them), the iterates, the progress bar and the
    stopping rule. ``evaluate`` and ``record`` are what the optimisers (``_sqp``, ``_optax``)
    call."""

    def __init__(self, spec: TuneSpec, cfg, scen, n_starts: int, store=None, progress=True):
        from tqdm import tqdm

        t = spec.tune
        self.spec, self.scen, self.store = spec, scen, store
        self.n_s = scen.size if scen else 1
        self.qs = spec.quantities()
        traced = closed_loop.traced_quantities(self.qs)  # the aircraft loop's margin: couplings
        self.fn = gradient_function(
            structure_of(cfg), spec.names, spec.coords, traced, spec.objective(), t.mode, True
        )
        over = scen.overrides(n_starts) if scen else None
        self.args = _run_batch(spec, cfg, n_starts * self.n_s, over)
        self.aircraft = closed_loop.AircraftMargin(cfg, self.args[0]) if traced != self.qs else None
        self.n_con = len(t.constraints) * self.n_s  # with scenarios: each at each scenario
        self.limits = dict(t.constraints)  # verify: the delay-margin limits in use
        self.rows: list[dict] = []
        self.per_scenario: dict = {}  # the last evaluation's per-scenario values, for the history
        self.timings: dict = {"scan_s": 0.0, "calls_s": [], "verify_s": []}
        self.best_so_far, self.since = np.inf, 0
        self.t0 = time.perf_counter()
        self.bar = tqdm(total=t.steps + 1, desc=f"tune {spec.name}", unit="it",
                        disable=not progress)  # fmt: skip

    def evaluate(self, x):
        """The objective, its gradient, the normalised constraints and theirs at the starts
        ``x`` (coordinates), over the scenarios where there are."""
        spec, scen = self.spec, self.scen
        batch = np.repeat(x, self.n_s, axis=0) if scen else x  # starts x scenarios, point-major
        t_call = time.perf_counter()
        vals, jac, metrics = self.fn(device_array(batch), *self.args)
        vals, jac = np.asarray(vals), np.asarray(jac)
        self.timings["calls_s"].append(time.perf_counter() - t_call)
        self.timings.setdefault("first_call_end_perf", time.perf_counter())  # CLI: since start
        if self.aircraft is not None:  # its margin on the host, its gradient by the chain rule
            vals, jac = self.aircraft.assemble(self.qs, vals, jac)
        status = np.asarray(metrics.status)
        if scen:
            vals, dJ, status, vs, ss, js = reduce_scenarios(spec, scen, vals, jac, status)
            self.per_scenario.update(scenario_quantities=vs, scenario_status=ss)
        else:
            vs, js, dJ = vals, jac, jac[:, 0, :]
        J = vals[:, 0]
        if spec.tune.log_objective:
            f = np.log(np.maximum(J, 1e-300))
            df = dJ / np.maximum(J, 1e-300)[:, None]
        else:
            f, df = J, dJ
        g, idx = normalised_constraints(spec, vs, self.limits)
        dg = (np.stack([js[..., i, :] * sc for i, sc in idx], -2) if idx
              else np.zeros((*g.shape, x.shape[1])))  # fmt: skip
        if scen:
            g, dg = robust.constraint_columns(g, dg)
        return vals, status, f, df, g, dg

    def record(self, it, x, vals, status, g, lagr, grad, lam) -> bool:
        """Keep iterate ``it`` (streamed to the store); True when the search should stop."""
        t = self.spec.tune
        feasible = (status == 0) & np.all(g <= 0, axis=-1)
        J = vals[:, 0]
        row = dict(
            iteration=it, x=x.copy(), params=params_of(x, self.spec.coords),
            objective=J, quantities=vals, violation=g, lagrangian=lagr,
            grad_norm=np.linalg.norm(grad, axis=-1), status=status, feasible=feasible,
            multipliers=lam.copy(), seconds=time.perf_counter() - self.t0, **self.per_scenario,
        )  # fmt: skip
        self.rows.append(row)
        if self.store is not None:
            self.store.append(row)
        self.bar.update(1)
        best_j = np.min(np.where(feasible, J, np.inf))
        best = _best_yet(self.spec, self.rows, self.limits)
        self.bar.set_postfix(best=f"{best:.4g}", feasible=int(feasible.sum()))
        if best_j < self.best_so_far * (1.0 - t.tol):
            self.best_so_far, self.since = best_j, 0
        elif np.isfinite(self.best_so_far):  # counted once there is a feasible point
            self.since += 1
        return it == t.steps or bool(t.patience and self.since >= t.patience)

    def history(self) -> dict:
        return {k: np.stack([r[k] for r in self.rows]) for k in self.rows[0]}

    def descend(self, x, lo, hi, its, st=None):
        """The spec's optimiser from ``x`` (``st``: the SQP state to go on from)."""
        t = self.spec.tune
        if t.method == "sqp":
            return _sqp(t, self.evaluate, self.record, x, lo, hi - lo, its, st, n_con=self.n_con)
        return _optax(self.spec, self.evaluate, self.record, x, lo, hi, hi - lo, its,
                      self.n_con), None  # fmt: skip

    def tighten(self, new: float, st) -> None:
        """Move the delay-margin limits so that the pitch one is ``new`` (the roll and yaw ones
        by the same ratio), rescaling the SQP state's columns; the stopping rule restarts."""
        key = "min_delay_margin_s"
        ratio = self.limits[key] / new
        self.best_so_far, self.since = np.inf, 0
        for k in DELAY_LIMITS:  # the roll and yaw delay margins move with the pitch one
            if k not in self.limits:
                continue
            j = list(self.limits).index(k)
            self.limits[k] = self.limits[k] / ratio
            if st is not None:
                for col in range(j * self.n_s, (j + 1) * self.n_s):  # at every scenario
                    st.rescale(col, ratio, self.spec.tune.trust_radius)
        self.limits[key] = new  # exactly (not through the ratio)


def _verify(search: _Search, x, lo, hi, its, st, n_verify: int) -> list[dict]:
    """``verify``'s rounds: check the best feasible point by simulation at the delay limit;
    where it fails raise the limit (where it passes after a failure, refine the bracket) and
    search on. Returns the rounds."""
    spec, scen, t = search.spec, search.scen, search.spec.tune
    key = "min_delay_margin_s"
    rounds: list[dict] = []
    while n_verify and key in search.limits:
        best = best_feasible(spec, search.history(), search.limits)
        if best is None:
            break
        t_check = time.perf_counter()
        ok = stable_up_to_delays(spec, best["params"], t.constraints[key], scen)
        search.timings["verify_s"].append(time.perf_counter() - t_check)
        stable = bool(ok.all())
        rounds.append({"limit": search.limits[key], "params": best["params"], "stable": stable,
                       "iteration": len(search.rows), "best": best, "limits": dict(search.limits),
                       "unstable": [scen.labels[k] for k in np.flatnonzero(~ok)] if scen
                       else []})  # fmt: skip
        if len(rounds) >= n_verify or len(search.rows) >= t.steps + 1:
            break  # out of checks / steps: reported as it is
        new = next_limit([(r["limit"], r["stable"]) for r in rounds], t.verify_step)
        if new is None:
            break  # verified, and the bracket (if any) is as fine as verify_step / 2
        # the prediction was optimistic (raise the limit) or a bracket is refined (lower it)
        search.tighten(new, st)
        x, st = search.descend(x, lo, hi, its, st)
    return rounds


def _answer(search: _Search, rounds: list[dict], hist: dict) -> dict | None:
    """The best feasible iterate under the limits in use; after a failed refining check, the
    last verified one at its limits (which it puts back in ``search.limits``)."""
    spec, scen = search.spec, search.scen
    passed = [r for r in rounds if r["stable"]]
    if rounds and not rounds[-1]["stable"] and passed:
        search.limits.update(passed[-1]["limits"])
        best = dict(passed[-1]["best"])
    else:
        best = best_feasible(spec, hist, search.limits)
    if best is not None and rounds:
        best["verified_stable_at_min_delay"] = any(r["params"] == best["params"] for r in passed)
    if best is not None and scen:
        best["scenarios"] = scenario_table(spec, scen, hist, best)
    return best


def tune(spec: TuneSpec, *, store=None, progress: bool = True) -> dict[str, Any]:
    """Run the tuner; ``store``: a ``io.tune_store.TuneWriter`` (iterates streamed to it)."""
    check_precision()  # the gradient function does not check: float64 unless asked
    cfg = config_of(spec)
    t = spec.tune
    scen = scenarios_of(spec, cfg)
    scan = None
    t_scan = time.perf_counter()
    if t.scan:
        x, scan = scan_starts(spec, scen)
    else:
        x = start_points(spec)
    scan_s = time.perf_counter() - t_scan
    lo, hi = bounds_in_coords(spec)
    search = _Search(spec, cfg, scen, x.shape[0], store, progress)
    search.timings["scan_s"] = scan_s  # the scan's runs come before the search's set-up
    its = iter(range(t.steps + 1))  # shared by the rounds of ``verify``
    n_verify, verify_note = verify_rounds(spec, cfg)
    x, st = search.descend(x, lo, hi, its)
    rounds = _verify(search, x, lo, hi, its, st, n_verify)
    hist = search.history()  # the search's rows are all in: built once
    best = _answer(search, rounds, hist)
    limits = search.limits
    search.bar.set_postfix(_final_postfix(best, limits, dict(t.constraints)))  # its answer
    search.bar.close()
    return {"history": hist, "best": best, "calls": len(search.rows),
            "starts": x.shape[0], "scan": scan, "limits": limits, "verify_runs": len(rounds),
            "verify_rounds": rounds, "verify_note": verify_note, "timings": search.timings,
            "scenarios": list(scen.labels) if scen else [],
            "excluded": list(scen.excluded) if scen else []}  # fmt: skip


def scenario_table(spec: TuneSpec, scen, hist: dict, best: dict) -> list[dict]:
    """The best iterate at every scenario: its label, status and quantities (the objective
    column is the scenario's own J)."""
    vs = hist["scenario_quantities"][best["iteration"], best["start"]]
    ss = hist["scenario_status"][best["iteration"], best["start"]]
    return [{"scenario": lb, "status": int(ss[k]),
             **dict(zip(spec.quantities(), map(float, vs[k]), strict=True))}
            for k, lb in enumerate(scen.labels)]  # fmt: skip


def next_limit(rounds: list[tuple[float, bool]], step: float) -> float | None:
    """The predicted-margin limit of the next check of ``verify``, from the checks so far
    (``(limit, stable)`` in order), or None to stop. No failure: None (the answer holds where
    the prediction put it). A failure with no pass at a higher limit: that limit raised by
    ``step`` (relative). A bracket, the highest failed limit below the lowest passed one above
    it, wider than ``step / 2`` (relative): its midpoint (one bisection of a raise of ``step``;
    the answer comes closer to the boundary the simulation allows). Else None."""
    fails = [lim for lim, ok in rounds if not ok]
    if not fails:
        return None
    lo = max(fails)
    above = [lim for lim, ok in rounds if ok and lim > lo]
    if not above:
        return lo * (1.0 + step)
    hi = min(above)
    if (hi - lo) / lo <= 0.5 * step * (1.0 + 1e-9):
        return None
    return 0.5 * (lo + hi)


DEFAULT_VERIFY = 3  # checks by simulation when the spec does not set verify


def verify_rounds(spec: TuneSpec, cfg=None) -> tuple[int, str]:
    """How many checks by simulation ``verify`` makes, and a note when the default was turned
    off: the spec's number where it sets one; unset, ``DEFAULT_VERIFY`` with a delay-margin
    constraint on a horizon that holds the divergence test's windows, else 0 (with the note
    where the horizon is what stops it)."""
    t = spec.tune
    if t.verify is not None:
        return t.verify, ""
    if "min_delay_margin_s" not in t.constraints:
        return 0, ""
    try:
        check_horizon(cfg or config_of(spec))
    except ConfigError as exc:
        return 0, f"not verified by simulation (the default verify = {DEFAULT_VERIFY}): {exc}"
    return DEFAULT_VERIFY, ""


def needs_horizon(spec: TuneSpec, final_check: bool = True) -> None:
    """A one-line ConfigError, before any run, when a check by simulation will be made (``verify``
    rounds, or the final ``check`` unless ``final_check`` is off) on a horizon too short for it
    (``check_horizon``)."""
    if "min_delay_margin_s" not in spec.tune.constraints:
        return
    if spec.tune.verify or (final_check and spec.tune.check_iterations):
        check_horizon(config_of(spec))


def check_horizon(cfg):
    """``cfg`` if its horizon holds the divergence test's two windows (``closed_loop.
    divergence.diverged``: the doublet's end + 4.5 s), else a one-line ConfigError
    (``--no-check`` and ``verify = 0`` skip the checks that need it)."""
    doublet_end = divergence.doublet_end(cfg)
    if cfg.duration_s < doublet_end + 4.5:
        raise ConfigError(
            f"the check by simulation needs duration_s >= doublet end + 4.5 s "
            f"({doublet_end + 4.5:g} s), got {cfg.duration_s:g} s (--no-check and verify = 0"
            " skip it)"
        )
    return cfg


def stable_at_delay(spec: TuneSpec, params: dict[str, float], delay_s: float, scen=None) -> bool:
    """One forward run of ``params`` with the pure delay ``delay_s`` at the plant input (one
    per scenario, a batch): does it stay stable (``closed_loop.divergence.diverged``: ok status,
    the rate error's oscillation not growing) in every scenario? The simulated side of the
    delay-margin constraint."""
    return bool(np.all(stable_at_delays(spec, params, delay_s, scen)))


def stable_at_delays(spec: TuneSpec, params: dict[str, float], delay_s: float, scen=None):
    """``stable_at_delay`` per scenario: ``(S,)`` bool (``(1,)`` without a set)."""
    over = {"save_every": 1, **{k: float(v) for k, v in params.items()}}
    cfg = check_horizon(config_of(spec, over))
    rows = [scen.row(k) for k in range(scen.size)] if scen else [{}]
    traj = simulate_batch(cfg, stack_params([default_params(cfg, delay_s=delay_s, **r)
                                             for r in rows]))  # fmt: skip
    return ~divergence.diverged(cfg, traj, watched_axes(spec))


def stable_up_to_delays(
    spec: TuneSpec, params: dict[str, float], delay_s: float, scen=None, n: int = VERIFY_SCAN
) -> np.ndarray:
    """Per scenario (``(S,)`` bool, ``(1,)`` without a set): stable at every one of ``n`` delays
    ``delay_s / n, 2 delay_s / n, ..., delay_s``, all scenarios x delays one batch. What
    ``verify`` checks: the simulated margin need not be monotone in the delay, so a run stable
    at the constraint's delay alone can hide an unstable band below it."""
    over = {"save_every": 1, **{k: float(v) for k, v in params.items()}}
    cfg = check_horizon(config_of(spec, over))
    rows = [scen.row(k) for k in range(scen.size)] if scen else [{}]
    delays = delay_s * np.arange(1, n + 1) / n
    _, first_unstable = divergence.first_unstable_delay(cfg, rows, delays, 0, watched_axes(spec))
    return np.isinf(first_unstable)


def _optax(spec, evaluate, record, x, lo, hi, width, its, n_con):
    """The optax descent on the augmented Lagrangian (or the penalty) (module docstring);
    ``n_con`` constraint columns."""
    t = spec.tune
    n_starts = x.shape[0]
    opt = _optimizer(spec)
    state = opt.init(jnp.asarray((x - lo) / width))
    lam = np.zeros((n_starts, n_con))
    rho = t.penalty
    last_ok = np.broadcast_to(lo, x.shape).copy()
    for it in its:
        vals, status, f, df, g, dg = evaluate(x)
        g_fin = np.where(np.isfinite(g), g, -1.0)  # no crossover: an infinite margin
        act = np.maximum(0.0, g_fin + lam / rho)
        lagr = f + np.sum(0.5 * rho * act**2 - lam**2 / (2 * rho), axis=-1)
        grad = df + (np.einsum("nc,ncp->np", rho * act, dg) if n_con else 0.0)
        grad = np.where(np.isfinite(grad), grad, 0.0)
        ok = status == 0
        if record(it, x, vals, status, g, lagr, grad, lam):
            break
        last_ok = np.where(ok[:, None], x, last_ok)
        u = (x - lo) / width
        updates, new_state = opt.update(jnp.asarray(grad * width), state, jnp.asarray(u))
        x_new = lo + width * (u + np.asarray(updates))
        x_new = np.where(ok[:, None], x_new, 0.5 * (x + last_ok))
        x = np.clip(x_new, lo, hi)
        state = _keep_rows(ok, new_state, state, n_starts)
        if t.method == "augmented_lagrangian" and n_con and (it + 1) % t.multiplier_every == 0:
            lam = np.where(ok[:, None], np.maximum(0.0, lam + rho * g_fin), lam)
    return x


def _sqp(t, evaluate, record, x, lo, width, its, st=None, nu=None, *, n_con):
    """The trust-region SQP of ``sqp.py``; a start whose first point diverged moves half-way
    to the lower corner of the box (the smallest learning rates) until one is ok. ``st``:
    a ``TrustState`` to go on from (after ``verify`` tightened a limit: its next steps are
    computed first). Returns the final points (coordinates) and the state."""
    from .sqp import TrustState

    n_starts = x.shape[0]
    if st is None:
        st = TrustState(n_starts, t.trust_radius, t.penalty)
        u = (x - lo) / width
        nu = np.zeros((n_starts, n_con))
    else:
        u_next, nu = st.steps(t.backoff)
        u = np.where(st.valid[:, None], u_next, st.u)
    for it in its:
        vals, status, f, df, g, dg = evaluate(lo + width * u)
        ok = status == 0
        df_u = np.where(np.isfinite(df), df * width, 0.0)
        dg_u = np.where(np.isfinite(dg), dg * width, 0.0)
        st.update(u, f, g, df_u, dg_u, ok, t.trust_max)
        lagr = np.where(ok, f + np.sum(nu * np.where(np.isfinite(g), g, 0.0), axis=-1), np.inf)
        if record(it, lo + width * u, vals, status, g, lagr, df_u, nu):
            break
        u_next, nu = st.steps(t.backoff)
        if st.valid.all() and st.converged(t.tol, t.trust_min).all():
            break  # every start feasible and its model predicts < tol: one more call is waste
        u = np.where(st.valid[:, None], u_next, 0.5 * u)
    return lo + width * st.u, st


def _keep_rows(ok, new, old, n: int):
    """The optimiser state: ``new`` for the rows that were ok, ``old`` for the others."""
    keep = jnp.asarray(ok)

    def pick(a, b):
        if a.ndim and a.shape[0] == n:
            return jnp.where(keep.reshape((-1,) + (1,) * (a.ndim - 1)), a, b)
        return a

    return jax.tree_util.tree_map(pick, new, old)


def _best_yet(spec: TuneSpec, rows: list[dict], limits: dict) -> float:
    """The progress bar's ``best``: the lowest J so far among the ok iterates feasible under the
    limits in use (as ``best_feasible`` picks the answer), inf before one is."""
    keys = ("feasible", "quantities", "status", "objective", "params")
    best = best_feasible(spec, {k: np.stack([r[k] for r in rows]) for k in keys}, limits)
    return np.inf if best is None else best["objective"]


def _final_postfix(best: dict | None, limits: dict, spec_limits: dict) -> dict:
    """The bar's last words: the answer's J (the one the result prints) and every limit that
    verification moved from the spec's."""
    out = {"best": "none feasible" if best is None else f"{best['objective']:.4g}"}
    for k, v in limits.items():
        if v != spec_limits.get(k):
            out[k] = f"{v:.4g} in use (the spec's {spec_limits.get(k):g})"
    return out


def best_feasible(spec: TuneSpec, hist: dict, limits: dict | None = None) -> dict | None:
    """The lowest J over the ok iterates feasible under ``limits`` (default: the spec's)."""
    feas = hist["feasible"]
    if limits is not None:
        g, _ = normalised_constraints(spec, hist["quantities"], limits)
        feas = (hist["status"] == 0) & np.all(g <= 0, axis=-1)
    J = np.where(feas, hist["objective"], np.inf)
    if not np.isfinite(J).any():
        return None
    it, k = np.unravel_index(np.argmin(J), J.shape)
    return {
        "iteration": int(it), "start": int(k), "objective": float(J[it, k]),
        "params": dict(zip(spec.names, map(float, hist["params"][it, k]), strict=True)),
        "quantities": dict(zip(spec.quantities(), map(float, hist["quantities"][it, k]),
                               strict=True)),
    }  # fmt: skip


def grid_values(
    spec: TuneSpec, points: dict[str, np.ndarray], chunk: int = 256, scen=None, over=None
) -> dict:
    """Forward runs at ``points`` (name -> (M,)): objective, the spec's quantities by the NumPy
    analysis path, status; in chunks of ``chunk`` runs (the last padded: one compile). With
    ``scen`` (``scenarios_of``) every point runs every scenario: the objective is reduced as
    the tuner reduces it, every other quantity is the worst, the status the worst, feasible
    where every scenario is; the per-scenario values are under ``"scenarios"`` (``(M, S)``
    each, and ``status``). ``over``: base-config keys for the runs (``check`` sets
    ``save_every``, which samples the history only: the metrics are the same bytes)."""
    if scen is None:
        return _grid_rows(spec, points, chunk, over)
    m = len(next(iter(points.values())))
    rows = {**{k: np.repeat(np.asarray(v), scen.size) for k, v in points.items()},
            **scen.overrides(m)}  # fmt: skip
    r = _grid_rows(spec, rows, chunk, over)
    qs = spec.quantities()
    vs = np.stack([r[q] for q in qs], -1).reshape(m, scen.size, len(qs))
    ss = r["status"].reshape(m, scen.size)
    t = spec.tune
    worst = robust.worst_quantities(qs, vs)
    worst[:, 0] = robust.reduction_weights(vs[..., 0], scen.weights, t.reduce, t.temperature,
                                           t.cvar_level)[0]  # fmt: skip
    g, _ = normalised_constraints(spec, vs)
    feasible = np.all((ss == 0) & np.all(g <= 0, axis=-1), axis=-1)
    per = {q: vs[..., i] for i, q in enumerate(qs)} | {"status": ss}
    return {**{q: worst[:, i] for i, q in enumerate(qs)}, "status": ss.max(-1),
            "violation": robust.constraint_columns(g), "feasible": feasible,
            "seconds": r["seconds"], "runs": r["runs"], "scenarios": per}  # fmt: skip


def _grid_rows(spec: TuneSpec, points: dict[str, np.ndarray], chunk: int, over=None) -> dict:
    """``grid_values`` of one run per point."""
    from ..analysis import Inputs, analyze_batch
    from ..analysis.coupling import coupling_of
    from ..analysis.excitation import config_law, learning_inputs, pe_levels
    from .objective import LEARNING_FIELDS

    cfg = config_of(spec, over)
    names = list(points)
    m = len(points[names[0]])
    obj = spec.objective()
    out = {q: np.empty(m) for q in spec.quantities()}
    status = np.empty(m, np.int32)
    margins = [q for q in out if q in MARGIN_AXES]
    air = closed_loop.QUANTITY in out
    law = config_law(cfg) if margins or air else None
    t0 = time.perf_counter()
    for a in range(0, m, chunk):
        b = min(a + chunk, m)
        idx = np.r_[np.arange(a, b), np.full(chunk - (b - a), b - 1)]
        rows = {n: np.asarray(points[n])[idx] for n in names}
        batch = run_rows(cfg, chunk, rows)
        # the metrics on the host: the reductions below run in NumPy (no small JAX programs)
        met = jax.tree.map(np.asarray, simulate_batch(cfg, batch).metrics)
        sl = slice(0, b - a)
        out["objective"][a:b] = np.asarray(objective_value(obj, met, cfg.duration_s))[sl]
        status[a:b] = np.asarray(met.status)[sl]
        if "hf_fraction" in out:
            out["hf_fraction"][a:b] = np.asarray(met.hf_fraction)[sl]
        if not (margins or air):
            continue
        pe = pe_levels(met.pe_alpha0, met.pe_alpha1, met.pe_gamma)
        learn = {k: np.asarray(getattr(batch, k)) for k in LEARNING_FIELDS}
        li = learning_inputs(learn, law)
        if air:  # the aircraft loop of each row (its own trim), at the run's couplings
            kp = np.stack([np.asarray(getattr(batch, k)) for k in pnames.AXIS_GROUPS["kp"]], -1)
            ki = np.stack([np.asarray(getattr(batch, k)) for k in pnames.AXIS_GROUPS["ki"]], -1)
            g, c = coupling_of(law, {**li, **pe, "kp": kp, "ki": ki})
            margin = closed_loop.AircraftMargin(cfg, batch).margin(np.asarray(g), np.asarray(c))
            out[closed_loop.QUANTITY][a:b] = margin[sl]
        if margins:
            gains = {"kp": np.asarray(cfg.kp)[None], "ki": np.asarray(cfg.ki)[None]}
            inputs, law_params = Inputs.split({**gains, **li, **pe})
            an = analyze_batch(inputs, law, **({} if isinstance(law, str) else law_params))
            for q in margins:
                key = "plant_delay_margin_s" if q.startswith("delay") else "plant_phase_margin_deg"
                out[q][a:b] = an[key][:, MARGIN_AXES[q]][sl]
    vals = np.stack([out[q] for q in spec.quantities()], -1)
    g, _ = normalised_constraints(spec, vals)
    feasible = (status == 0) & np.all(g <= 0, axis=-1)
    return {**out, "status": status, "violation": g, "feasible": feasible,
            "seconds": time.perf_counter() - t0, "runs": m}  # fmt: skip


def objective_map(spec: TuneSpec, n: int) -> dict:
    """An ``n x n`` map over the box of two parameters (evenly spaced in their coordinates)."""
    if len(spec.names) != 2:
        raise ValueError("an objective map needs exactly two parameters")
    lo, hi = bounds_in_coords(spec)
    axes = [np.linspace(lo[i], hi[i], n) for i in range(2)]
    X, Y = np.meshgrid(*axes, indexing="ij")
    p = params_of(np.stack([X.ravel(), Y.ravel()], -1), spec.coords)
    res = grid_values(spec, {spec.names[0]: p[:, 0], spec.names[1]: p[:, 1]},
                      scen=scenarios_of(spec))  # fmt: skip
    res.pop("scenarios", None)
    shaped = {k: (v.reshape(n, n, *np.shape(v)[1:]) if np.ndim(v) and np.shape(v)[0] == n * n
                  else v) for k, v in res.items()}  # fmt: skip
    return {"x": axes[0], "y": axes[1], **shaped}


def check(
    spec: TuneSpec, params: dict[str, float], iterations: int | None = None, scen=None
) -> dict:
    """The best point checked by simulation: predicted margins (NumPy analysis of the
    undelayed run), the delay margin by bisection from a wide bracket, the first unstable delay
    of a scan (``CHECK_SCAN`` delays from 0.1 to 2 x the limit, one batch, narrowed by the same
    number of bisections: right where the margin is not monotone in the delay;
    ``closed_loop.divergence``), and whether a run at the constraint's delay stays stable.
    ``stable_up_to_min_delay``: that run is stable and no scanned delay up to the limit
    diverges. ``check_disagrees``: the bisection and the run at the limit disagree (the
    bracket above the limit and the run unstable, or below it and the run stable), or the
    bisection found a stable delay beyond the first unstable scanned one (a margin not
    monotone in the delay). With ``scen`` at every scenario (one batch each): the top-level
    values are the worst (the smallest bracket, stable and feasible where every scenario is),
    ``scenarios`` the table, ``binding`` the scenarios unstable at or below the constraint's
    delay or, where none is, the one with the smallest first unstable delay."""
    pts = {k: np.array([v]) for k, v in params.items()}
    labels = scen.labels if scen else ("",)
    iters = spec.tune.check_iterations if iterations is None else iterations
    dm_min = spec.tune.constraints.get("min_delay_margin_s")
    delays = None
    with ThreadPoolExecutor(1) as pool:
        if iters and dm_min is not None:  # the runs beside the analysis: independent work
            over = {"save_every": 1, **{k: float(v) for k, v in params.items()}}
            cfg = check_horizon(config_of(spec, over))
            # the point's per-axis rates (default_params reads them from cfg) at every scenario
            rows = [{"gamma": cfg.gamma, **(scen.row(k) if scen else {})}
                    for k in range(len(labels))]  # fmt: skip
            scan = dm_min * np.arange(1, CHECK_SCAN + 1) / (CHECK_SCAN // 2)  # 0.1 .. 2 x limit
            # the bisection, the scan and the run at the limit, their runs batched together
            delays = pool.submit(divergence.delay_checks, cfg, rows, scan, iters, dm_min, 1e-3,
                                 None, watched_axes(spec))  # fmt: skip
        # with the delay checks' history sampling: their compiled program, one fewer to load
        # (save_every samples the history only: the metrics are the same bytes, tested)
        res = grid_values(spec, pts, 1 if scen is None else scen.size, scen, {"save_every": 1})
        d = delays.result() if delays is not None else None
    per = res.pop("scenarios", None)
    out = {k: float(np.asarray(v).ravel()[0]) for k, v in res.items()
           if k not in ("violation", "feasible", "runs", "seconds")}  # fmt: skip
    out["feasible_by_analysis"] = bool(res["feasible"][0])
    table = _analysis_table(spec, per, labels)
    if d is not None:
        limit = (dm_min, cfg.delay_max_s)
        out.update(_delay_verdicts(d, limit, table, scan, labels if scen else None))
    if scen:
        out["scenarios"] = table
    return out


def _analysis_table(spec: TuneSpec, per: dict | None, labels) -> list[dict]:
    """The check's table, a row per scenario: the analysis' quantities, status and
    feasibility at each (``per``: ``grid_values``' per-scenario values; None without)."""
    table = [{"scenario": lb} for lb in labels]
    if per is not None:
        gc, _ = normalised_constraints(spec, np.stack([per[q][0] for q in spec.quantities()], -1))
        for k, row in enumerate(table):
            row.update(
                {q: float(per[q][0, k]) for q in spec.quantities()},
                status=int(per["status"][0, k]),
                feasible_by_analysis=bool(per["status"][0, k] == 0 and np.all(gc[k] <= 0)),
            )
    return table


def _delay_verdicts(d: dict, limit: tuple, table: list[dict], scan, labels) -> dict:
    """The delay checks' verdicts (``divergence.delay_checks``' ``d``; ``limit``: the
    constraint's delay and the runs' longest): each scenario's written into its row of
    ``table``, the worst returned; ``labels`` (with scenarios) name the binding ones."""
    dm_min, delay_max_s = limit
    lo, hi = d["bisected_lo"], d["bisected_hi"]
    f_lo, f_hi = d["first_unstable_lo"], d["first_unstable_hi"]
    stable = ~d["diverges_at_limit"]
    below = np.isfinite(f_hi) & (f_hi <= dm_min * (1 + 1e-12))  # a delay <= limit diverges
    # the bisection against the run at the limit, and against the scan: a stable delay
    # found beyond the first unstable scanned one (the margin is not monotone there)
    disagree = ((lo >= dm_min) & ~stable) | ((hi <= dm_min) & stable) | (lo > f_hi)
    for k, row in enumerate(table):
        row.update(
            bisected_lo_s=float(lo[k]),
            bisected_hi_s=float(hi[k]),
            first_unstable_lo_s=float(f_lo[k]),
            first_unstable_hi_s=float(f_hi[k]),
            stable_at_min_delay=bool(stable[k]),
            stable_up_to_min_delay=bool(stable[k] & ~below[k]),
            check_disagrees=bool(disagree[k]),
        )
    out = dict(
        bisected_lo_s=float(lo.min()), bisected_hi_s=float(hi.min()),
        first_unstable_lo_s=float(f_lo.min()), first_unstable_hi_s=float(f_hi.min()),
        scanned_delays_s=[float(scan[0]), float(scan[-1]), int(scan.size)],
        stable_at_min_delay=bool(stable.all()),
        stable_up_to_min_delay=bool(np.all(stable & ~below)),
        check_disagrees=bool(disagree.any()),
        min_delay_margin_s=dm_min, delay_max_s=delay_max_s,
    )  # fmt: skip
    if labels is not None:
        bad = np.flatnonzero(~stable | below)
        out["binding"] = [labels[k] for k in (bad if len(bad) else [int(np.argmin(f_hi))])]
    return out
