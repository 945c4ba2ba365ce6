"""A robot's nominal model identified from fault-free recordings, by gradient descent through
`fdi.robots`: `identify`, and the identified parameters' file (`save_parameters`, `load_parameters`).

Fitted: every body's inertial parameters (mass, centre of mass, inertia), each joint's armature,
viscous friction and Coulomb friction per direction (the tanh law's levels T⁺, T⁻); the tanh
smoothing velocity stays the config's `coulomb_velocity` (one number per robot, as `fdi.sim.Plant`
takes it; a fitted one would drive the stiff law towards the RK4 step's stability limit). Each
body is held as its log-Cholesky parameters θ (Rucker & Wensing 2022, "Smooth parameterization of
rigid-body inertia"; pinocchio's `LogCholeskyParameters` order):

    θ = (α, d1, d2, d3, s12, s23, s13, t1, t2, t3),
    U = e^α [[e^d1, s12, s13, t1], [0, e^d2, s23, t2], [0, 0, e^d3, t3], [0, 0, 0, 1]],
    J = U Uᵀ = [[Σ, h], [hᵀ, m]]  (the pseudo-inertia about the body frame's origin),

so m = e^{2α} > 0, h = m·c with c = t, Σ = ½tr(Ī)·1 − Ī positive definite: Ī = tr(Σ)·1 − Σ is
positive definite and satisfies the triangle inequalities, for every θ (every θ is a physical body,
and every physical body with a positive-definite J is one θ). Armature and friction are
scale·softplus(x) > 0, the scales from the data (torque / acceleration, torque / velocity, torque).

Loss: the one-step velocity prediction error. For every fault-free interval the model predicts
q̇(t+Δt) from the measured q(t), q̇(t) and the torque held over the interval, by the same RK4
integration (substeps, smoothed Coulomb friction) as `fdi.sim.Plant`; the squared error, per joint
divided by the mean square of that joint's velocity increments, is averaged, plus a small ridge
`prior`·|x − x₀|² towards the nominal model that holds the parameters the data cannot determine.
Why this loss rather than the inverse-dynamics torque error: it needs no differentiated data (an
acceleration by finite differences of noisy velocities has noise ~σ_q̇/Δt), it has the data's own
model class (with the right parameters the error of a noise-free simulation is zero, where the
finite-difference torque error is not), and it is the residual the model-based residual generator
computes. Both errors are reported (`Errors`). Optimiser: full-batch L-BFGS with a strong-Wolfe
line search on the standardised parameters; where the search steps so far that the model overflows
(a non-finite parameter or objective), its best finite iterate goes on, with a warning.

Held-out check (`split_held_out`, `compare`): the model is fitted on part of the data and the
nominal and the fitted models are compared on the rest, in both errors per joint. A fitted model
whose held-out rms error exceeds the nominal's by more than `tolerance` (5 %) in either quantity on
any joint is refused: `Identification.accepted` is False, `reason` names the joint, the quantity
and both figures, a warning says so, and `Identification.model` is the nominal model.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import torch
import torch.nn.functional as F

from fdi.files import read_json, write_json
from fdi.robots import Robot
from fdi.sim.plant import COULOMB_VELOCITY, Plant, check_dt, check_substeps, default_substeps
from fdi.checks import check_finite, finite_number, integer

FORMAT = "fdi-identified-model"
VERSION = 1
FLOOR = 1e-3   # zero nominal armature/friction start at this fraction of their scale (softplus > 0)
HELD_OUT = 0.25   # the fraction of the runs (of a single run: of its time) held out from the fit
TOLERANCE = 0.05  # the held-out rms error increase per joint and quantity beyond which a fit is refused

log = logging.getLogger(__name__)


# ------------------------------------------------------------------------------- parametrisation
def log_cholesky_inertia(theta: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(mass (n,), com (n, 3), inertia about the COM (n, 3, 3)) of log-Cholesky parameters (n, 10)."""
    alpha, d, s12, s23, s13, t = theta[:, 0], theta[:, 1:4], theta[:, 4], theta[:, 5], theta[:, 6], theta[:, 7:]
    zero, one = torch.zeros_like(alpha), torch.ones_like(alpha)
    e = d.exp()
    U = torch.stack([torch.stack([e[:, 0], s12, s13, t[:, 0]], -1),
                     torch.stack([zero, e[:, 1], s23, t[:, 1]], -1),
                     torch.stack([zero, zero, e[:, 2], t[:, 2]], -1),
                     torch.stack([zero, zero, zero, one], -1)], -2) * alpha.exp()[:, None, None]
    J = U @ U.transpose(1, 2)
    mass, sigma = J[:, 3, 3], J[:, :3, :3]
    eye = torch.eye(3, dtype=theta.dtype, device=theta.device)
    about_origin = sigma.diagonal(dim1=1, dim2=2).sum(-1)[:, None, None] * eye - sigma
    com = t
    shift = mass[:, None, None] * ((com * com).sum(-1)[:, None, None] * eye - com[:, :, None] * com[:, None, :])
    return mass, com, about_origin - shift


def inertia_log_cholesky(mass: torch.Tensor, com: torch.Tensor, inertia: torch.Tensor,
                         floor: float = 1e-6) -> tuple[torch.Tensor, list[int]]:
    """Log-Cholesky parameters (n, 10) of bodies (mass, COM, inertia about the COM), and the bodies
    whose pseudo-inertia was not positive definite (zero mass, or inertia violating the triangle
    inequality): their eigenvalues are raised to `floor`·the largest, the nearest physical body."""
    eye = torch.eye(3, dtype=mass.dtype, device=mass.device)
    about_origin = inertia + mass[:, None, None] * ((com * com).sum(-1)[:, None, None] * eye
                                                    - com[:, :, None] * com[:, None, :])
    sigma = 0.5 * about_origin.diagonal(dim1=1, dim2=2).sum(-1)[:, None, None] * eye - about_origin
    h = mass[:, None] * com
    J = torch.cat([torch.cat([sigma, h[:, :, None]], 2), torch.cat([h[:, None, :], mass[:, None, None]], 2)], 1)
    values, vectors = torch.linalg.eigh(0.5 * (J + J.transpose(1, 2)))
    least = floor * values[:, -1:].clamp_min(floor)
    projected = [i for i in range(len(mass)) if bool(values[i, 0] < least[i, 0])]
    J = vectors @ torch.diag_embed(values.maximum(least)) @ vectors.transpose(1, 2)
    flip = torch.arange(3, -1, -1, device=J.device)
    U = torch.linalg.cholesky(J[:, flip][:, :, flip])[:, flip][:, :, flip]   # J = U Uᵀ, U upper triangular
    scale = U[:, 3, 3]
    V = U / scale[:, None, None]
    theta = torch.stack([scale.log(), *V.diagonal(dim1=1, dim2=2)[:, :3].log().unbind(-1), V[:, 0, 1], V[:, 1, 2],
                         V[:, 0, 2], V[:, 0, 3], V[:, 1, 3], V[:, 2, 3]], -1)
    return theta, projected


def softplus_inverse(y: torch.Tensor) -> torch.Tensor:
    return y + torch.log(-torch.expm1(-y))


# ------------------------------------------------------------------------------- data and errors
@dataclass(frozen=True)
class Transitions:
    """Fault-free sample intervals, (N, n) each: the measured state at t, the torque held over the
    interval, and the measured state at t + Δt; `run` (N,): the recorded run of each interval (None:
    one run), the intervals of a run in time order."""
    q: torch.Tensor
    qd: torch.Tensor
    tau: torch.Tensor
    q_next: torch.Tensor
    qd_next: torch.Tensor
    run: torch.Tensor | None = None

    @staticmethod
    def of_runs(q: Sequence[torch.Tensor], qd: Sequence[torch.Tensor], tau: Sequence[torch.Tensor],
                labels: Sequence[torch.Tensor | None] | None = None,
                groups: Sequence[object] | None = None) -> "Transitions":
        """The fault-free intervals (label 0, or all without labels) of runs q, qd (T+1, n) and tau
        (at least T rows; row t is held over interval t). groups: one key per run, equal for the
        windows of one recorded run (default: every run its own)."""
        keys = list(range(len(q))) if groups is None else list(groups)
        if len(keys) != len(q):
            raise ValueError(f"groups: {len(keys)} keys for {len(q)} runs")
        index = {key: i for i, key in enumerate(dict.fromkeys(keys))}
        parts: list[list[torch.Tensor]] = [[] for _ in range(6)]
        for b, (qb, qdb, taub) in enumerate(zip(q, qd, tau)):
            T = qb.shape[0] - 1
            keep = torch.ones(T, dtype=torch.bool) if labels is None or labels[b] is None else labels[b][:T] == 0
            run = torch.full((T,), index[keys[b]], dtype=torch.int64)
            for part, x in zip(parts, (qb[:-1], qdb[:-1], taub[:T], qb[1:], qdb[1:], run)):
                part.append(x[keep])
        out = Transitions(*(torch.cat(p) for p in parts))
        if len(out.q) == 0:
            raise ValueError("identification: no fault-free sample interval in the runs")
        return out

    def __len__(self) -> int:
        return len(self.q)

    def subset(self, keep: torch.Tensor) -> "Transitions":
        """The intervals where the boolean mask `keep` (N,) is True."""
        return Transitions(*(None if x is None else x[keep] for x in
                             (self.q, self.qd, self.tau, self.q_next, self.qd_next, self.run)))

    def to(self, like: Robot) -> "Transitions":
        """The data in the robot's dtype and device."""
        return Transitions(*(x.to(dtype=like.dtype, device=like.device) for x in
                             (self.q, self.qd, self.tau, self.q_next, self.qd_next)),
                           None if self.run is None else self.run.to(like.device))


def split_held_out(data: Transitions, fraction: float = HELD_OUT, seed: int = 0) -> tuple[Transitions, Transitions, str]:
    """(fit part, held-out part, the rule applied). Several runs: round(fraction·runs) whole runs
    (at least one, and one left to fit) drawn by a permutation seeded with `seed`; one run: its
    intervals cut into round(1/fraction) contiguous blocks of time, one drawn by `seed` held out."""
    runs = torch.zeros(len(data), dtype=torch.int64) if data.run is None else data.run.cpu()
    ids = runs.unique()
    generator = torch.Generator().manual_seed(seed)
    if len(ids) > 1:
        count = min(max(round(fraction * len(ids)), 1), len(ids) - 1)
        held = ids[torch.randperm(len(ids), generator=generator)[:count]]
        mask = torch.isin(runs, held)
        rule = f"{count} of {len(ids)} runs held out"
    else:
        blocks = max(round(1 / fraction), 2)
        if len(data) < 2 * blocks:
            raise ValueError(f"identification: {len(data)} fault-free sample intervals in one run, too few to hold "
                             f"out one of {blocks} blocks of time (needs at least {2 * blocks})")
        block = int(torch.randint(blocks, (), generator=generator))
        position = torch.arange(len(data)) * blocks // len(data)
        mask = position == block
        rule = f"time block {block + 1} of {blocks} of the run held out"
    mask = mask.to(data.q.device)
    return data.subset(~mask), data.subset(mask), rule


@dataclass(frozen=True)
class Errors:
    """Root-mean-square errors per joint of a model on transitions: the one-step velocity prediction
    (rad/s) and the inverse-dynamics torque with accelerations by finite differences (N·m)."""
    velocity: list[float]
    torque: list[float]

    def as_dict(self) -> dict:
        return {"velocity_rms": self.velocity, "torque_rms": self.torque}


def predict_velocity(plant: Plant, data: Transitions, dt: float, substeps: int) -> torch.Tensor:
    """q̇(t+Δt) (N, n) by `substeps` RK4 steps from the measured state at t, the torque held."""
    q, qd, h = data.q, data.qd, dt / substeps
    for _ in range(substeps):
        q, qd = plant.step(q, qd, data.tau, h, None)
    return qd


def predict_torque(plant: Plant, data: Transitions, dt: float) -> torch.Tensor:
    """The torque (N, n) the model needs over each interval: inverse dynamics at the interval's
    midpoint state, with the acceleration (q̇(t+Δt) − q̇(t))/Δt (second-order accurate)."""
    q, qd = 0.5 * (data.q + data.q_next), 0.5 * (data.qd + data.qd_next)
    qdd = (data.qd_next - data.qd) / dt
    if plant.coulomb_velocity > 0 and bool((plant.robot.coulomb != 0).any()):
        smooth = plant.robot.with_parameters(coulomb=torch.zeros_like(plant.robot.coulomb))
        return smooth.inverse_dynamics(q, qd, qdd) + plant.coulomb(qd)
    return plant.robot.inverse_dynamics(q, qd, qdd)


def errors(robot: Robot, data: Transitions, dt: float, substeps: int | None = None,
           coulomb_velocity: float = COULOMB_VELOCITY) -> Errors:
    """The one-step velocity and the torque errors of `robot` on `data` (see `Errors`)."""
    substeps = default_substeps(dt) if substeps is None else substeps
    plant = Plant(robot, coulomb_velocity)
    with torch.no_grad():
        velocity = predict_velocity(plant, data, dt, substeps) - data.qd_next
        torque = predict_torque(plant, data, dt) - data.tau
    return Errors(velocity.pow(2).mean(0).sqrt().tolist(), torque.pow(2).mean(0).sqrt().tolist())


def compare(nominal: Errors, fitted: Errors, joint_names: Sequence[str], tolerance: float = TOLERANCE) -> str | None:
    """None where the fitted model's rms errors are within (1 + tolerance)·the nominal's on every
    joint in both quantities; else a sentence naming the worst increase (joint, quantity, both
    figures) and the other joints and quantities that got worse."""
    worse = []
    for quantity, unit, before, after in (("one-step velocity", "rad/s", nominal.velocity, fitted.velocity),
                                          ("torque", "N·m", nominal.torque, fitted.torque)):
        for name, x, y in zip(joint_names, before, after):
            if y > (1 + tolerance) * x:
                worse.append((y / x if x > 0 else math.inf, name, quantity, unit, x, y))
    if not worse:
        return None
    worse.sort(key=lambda w: -w[0])
    ratio, name, quantity, unit, x, y = worse[0]
    text = (f"joint {name!r}: held-out {quantity} rms error {y:.4g} {unit} with the identified model against "
            f"{x:.4g} {unit} with the nominal one ({ratio:.3g}×, tolerance {1 + tolerance:.3g}×)")
    others = ", ".join(f"{w[1]!r} {w[2]} {w[0]:.3g}×" for w in worse[1:])
    return text + (f"; also worse: {others}" if others else "")


# ------------------------------------------------------------------------------- the fit
@dataclass(frozen=True)
class Identification:
    """The fitted model and the nominal one; their errors on the fit part (`before`, `after`) and on
    the held-out part (`heldout_before`, `heldout_after`) of the data, split by `held_out` (the rule
    applied); whether the fitted model passed the held-out check (`accepted`, else `reason`); the
    optimiser's record."""
    robot: Robot
    nominal: Robot
    before: Errors
    after: Errors
    heldout_before: Errors
    heldout_after: Errors
    held_out: str
    accepted: bool
    reason: str | None
    loss: list[float]             # the objective at the nominal model and after the fit
    iterations: int
    projected: list[str]          # links whose nominal inertia was not physical (see inertia_log_cholesky)

    @property
    def model(self) -> Robot:
        """The model to use: the fitted one if accepted, else the nominal one."""
        return self.robot if self.accepted else self.nominal

    def as_dict(self) -> dict:
        """The errors, the split, the decision and the optimiser's record, as plain data."""
        return {"before": self.before.as_dict(), "after": self.after.as_dict(),
                "heldout_before": self.heldout_before.as_dict(), "heldout_after": self.heldout_after.as_dict(),
                "held_out": self.held_out, "accepted": self.accepted, "reason": self.reason,
                "loss": self.loss, "iterations": self.iterations}


class _Parameters:
    """The unconstrained vector x ↦ the robot's parameters (see the module docstring)."""

    def __init__(self, nominal: Robot, data: Transitions, dt: float):
        self.nominal = nominal
        theta, projected = inertia_log_cholesky(nominal.mass, nominal.com, nominal.inertia)
        self.projected = [nominal.link_names[i] for i in projected]
        rms = lambda x: x.pow(2).mean(0).sqrt().clamp_min(1e-12)  # noqa: E731
        torque = rms(data.tau)
        self.scales = {"armature": torque / rms((data.qd_next - data.qd) / dt), "viscous": torque / rms(data.qd),
                       "coulomb": torque[:, None].expand(-1, 2)}
        signs = torch.tensor([1.0, -1.0], dtype=nominal.dtype, device=nominal.device)
        start = {"armature": nominal.armature, "viscous": nominal.viscous, "coulomb": nominal.coulomb * signs}
        raw = [softplus_inverse((start[k] / self.scales[k]).clamp_min(FLOOR)) for k in self.scales]
        self.signs = signs
        self.shapes = [theta.shape, *(r.shape for r in raw)]
        self.x0 = torch.cat([theta.reshape(-1), *(r.reshape(-1) for r in raw)]).detach()

    def robot(self, x: torch.Tensor) -> Robot:
        parts = list(torch.split(x, [math.prod(s) for s in self.shapes]))
        theta, *raw = (p.reshape(s) for p, s in zip(parts, self.shapes))
        mass, com, inertia = log_cholesky_inertia(theta)
        values = {k: self.scales[k] * F.softplus(r) for k, r in zip(self.scales, raw)}
        values["coulomb"] = values["coulomb"] * self.signs
        if not all(bool(torch.isfinite(v).all()) for v in (mass, com, inertia, *values.values())):
            raise _Diverged  # a step far enough for e^{2α} to overflow
        return self.nominal.with_parameters(mass=mass, com=com, inertia=inertia, **values)


def identify(nominal: Robot, data: Transitions, dt: float, *, substeps: int | None = None,
             coulomb_velocity: float = COULOMB_VELOCITY, iterations: int = 200, prior: float = 1e-6,
             held_out: float = HELD_OUT, seed: int = 0, tolerance: float = TOLERANCE) -> Identification:
    """Fit `nominal`'s inertial parameters, armature and friction to fault-free `data` sampled at
    `dt` (s) by minimising the one-step velocity prediction error, and check the fit on held-out
    data (module docstring).

    substeps, coulomb_velocity: the model's RK4 steps per interval and Coulomb smoothing (as the
    plant's, `fdi.sim.rollout`); iterations: L-BFGS iterations at most; prior: the weight of the
    ridge towards the nominal parameters (relative to the normalised error, ~1 for a model that
    predicts no change of velocity); held_out, seed: the fraction held out and the seed of its draw
    (`split_held_out`); tolerance: the relative rms error increase refused (`compare`)."""
    if not isinstance(nominal, Robot):
        raise TypeError(f"nominal: expected an fdi.robots.Robot, got {type(nominal).__name__}")
    dt = check_dt(dt)
    substeps = default_substeps(dt) if substeps is None else check_substeps(substeps)
    integer("iterations", iterations, at_least=1)
    integer("seed", seed, at_least=0)
    finite_number("prior", prior, at_least=0)
    finite_number("tolerance", tolerance, at_least=0)
    if not 0 < finite_number("held_out", held_out) < 1:
        raise ValueError(f"held_out: the fraction held out must be in (0, 1), got {held_out!r}")
    if data.q.shape[-1] != nominal.dof:
        raise ValueError(f"data: {data.q.shape[-1]} joints, the robot {nominal.name!r} has {nominal.dof}")
    if len(data) < 2:
        raise ValueError(f"identification needs at least 2 fault-free sample intervals, got {len(data)}")
    data = data.to(nominal)
    for name in ("q", "qd", "tau", "q_next", "qd_next"):
        check_finite(f"data.{name}", getattr(data, name))
    fit_data, test_data, rule = split_held_out(data, held_out, seed)
    fitted, loss, steps, projected = _fit(nominal, fit_data, dt, substeps, coulomb_velocity, iterations, prior)
    measure = lambda robot, part: errors(robot, part, dt, substeps, coulomb_velocity)  # noqa: E731
    heldout_before, heldout_after = measure(nominal, test_data), measure(fitted, test_data)
    reason = compare(heldout_before, heldout_after, nominal.joint_names, tolerance)
    if reason is not None:
        log.warning("identification refused, the nominal model is kept: %s", reason)
    return Identification(fitted, nominal, measure(nominal, fit_data), measure(fitted, fit_data), heldout_before,
                          heldout_after, rule, reason is None, reason, loss, steps, projected)


def _fit(nominal: Robot, data: Transitions, dt: float, substeps: int, coulomb_velocity: float, iterations: int,
         prior: float) -> tuple[Robot, list[float], int, list[str]]:
    """(fitted robot, objective before and after, L-BFGS iterations, projected links)."""
    params = _Parameters(nominal, data, dt)
    weight = 1.0 / (data.qd_next - data.qd).pow(2).mean(0).clamp_min(1e-30)

    def objective(x: torch.Tensor) -> torch.Tensor:
        plant = Plant(params.robot(x), coulomb_velocity)
        error = predict_velocity(plant, data, dt, substeps) - data.qd_next
        return (error.pow(2).mean(0) * weight).mean() + prior * (x - params.x0).pow(2).sum()

    x = params.x0.clone().requires_grad_(True)
    optimizer = torch.optim.LBFGS([x], lr=1.0, max_iter=iterations, history_size=20, tolerance_grad=1e-10,
                                  tolerance_change=1e-14, line_search_fn="strong_wolfe")
    with torch.no_grad():
        first = float(objective(params.x0))
    best = {"loss": first, "x": params.x0.clone()}  # the search can step where the model overflows

    def closure() -> torch.Tensor:
        optimizer.zero_grad()
        loss = objective(x)
        loss.backward()
        value = float(loss.detach())
        if math.isfinite(value) and value < best["loss"]:
            best.update(loss=value, x=x.detach().clone())
        return loss

    try:
        optimizer.step(closure)
        with torch.no_grad():
            last = float(objective(x))
    except _Diverged:
        last = math.nan
    steps = optimizer.state[optimizer._params[0]].get("n_iter", 0)
    final = x.detach()
    if not math.isfinite(last):
        log.warning("identification: the L-BFGS search reached non-finite parameters or objective after %d "
                    "iterations; its best finite iterate (objective %.4g, from %.4g) goes to the held-out check",
                    steps, best["loss"], first)
        final, last = best["x"], best["loss"]
    fitted = params.robot(final)
    return fitted, [first, last], int(steps), params.projected


class _Diverged(Exception):
    """The line search stepped to parameters whose model is not finite (a mass e^{2α} that overflowed)."""


# ------------------------------------------------------------------------------- the file
def save_parameters(path: str | Path, identification: Identification, **about) -> Path:
    """Write the parameters of `identification.model` (JSON, atomically: the identified ones, or
    the nominal ones where the fit was refused) with the errors and the decision; `about`: plain
    data recorded with them (e.g. the recording and the settings)."""
    robot = identification.model
    return write_json(path, {
        "format": FORMAT, "version": VERSION, "robot": robot.name, "joint_names": list(robot.joint_names),
        "parameters": {name: value.tolist() for name, value in robot.parameters.items()},
        **identification.as_dict(), "projected_links": identification.projected, **about})


def load_parameters(path: str | Path, robot: Robot) -> Robot:
    """`robot` with the parameters of an identified-model file; errors name the file and field."""
    data = read_json(path)
    if data is None:
        raise FileNotFoundError(f"identified model not found: {path}")
    if not isinstance(data, dict) or data.get("format") != FORMAT or data.get("version") != VERSION:
        raise ValueError(f"{path}: not an {FORMAT} file of version {VERSION}")
    if data.get("joint_names") != list(robot.joint_names):
        raise ValueError(f"{path}: identified for joints {data.get('joint_names')}, the robot {robot.name!r} has "
                         f"{list(robot.joint_names)}")
    try:
        return robot.with_parameters(**{k: torch.tensor(v, dtype=robot.dtype) for k, v in data["parameters"].items()})
    except (KeyError, TypeError, ValueError) as err:
        raise ValueError(f"{path}: parameters: {err}") from err
