"""``vdscsm calibrate``: the parameters the paper does not give, fitted to a lab run.

The model of every settled window of the log (``calibration_data``) is forward statics
(``forward_statics``, with the cables sliding the way they moved last, ``hole_friction``)
at the window's pay-outs, radius and payload. The pay-outs are the host's, converted back
to spool turns and forward again with the fitted spool radius r_s, from the start the
fitted pre-tension gives (the host takes its first feedback as the straight arm at the
pre-tension), plus an offset per cable if ``encoder_offsets`` is fitted. It predicts the
drivers' holding currents, T r_s / (N eta k_t), and, with motion capture, the end point.

``scipy.optimize.least_squares`` minimises the residuals, each divided by its sensor's
noise (``current_noise_A``, ``mocap_noise_m``); its Jacobian is by implicit
differentiation of the equilibria, dq/dtheta = K^-1 dQ/dtheta (K the model's analytic
stiffness, eq. 19), with the partial derivatives at fixed q by finite differences. From
the Jacobian at the optimum come every estimate's standard error (the residuals' own
variance times (J^T J)^-1) and their correlations, and the singular values of J: its rank
and condition number. A parameter whose standard error exceeds ``identifiable_within`` of
its value (of its scale, for a parameter that may be 0) is one the data cannot identify:
it is reported as not identified, never with a number, and the calibrated parameters keep
its prior value. It stays in the fit all the same (a nuisance parameter), so that a prior
that is wrong does not bias the others; only a parameter in a null direction of J (one the
data cannot move at all) is held at its prior and the rest fitted again.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import least_squares

from analysis.calibration_data import Window
from vdscsm_drake.arm import Arm
from vdscsm_drake.cable_drive_model import CableDriveModel
from vdscsm_drake.cables import spool_payouts_m, unstretched_lengths_from_payout_m
from vdscsm_drake.errors import InputError
from vdscsm_drake.forward_statics import forward_statics
from vdscsm_drake.params import Params
from vdscsm_drake.statics import Loads, StaticsTerms, statics_terms

ENCODER_OFFSETS = "encoder_offsets"


@dataclass(frozen=True)
class Fittable:
    """How a parameter enters the fit: value = prior * x (``scale`` None: a positive
    parameter, relative steps, x in [0.2, 5]) or prior + scale * x (one that may be 0,
    within [low, high] [its unit])."""

    unit: str
    scale: float | None = None
    low: float = 0.0
    high: float = np.inf


# The parameters ``calibrate`` can fit (params paths), and the cables' encoder offsets.
FITTABLE: dict[str, Fittable] = {
    "cables.spool_radius_m": Fittable("m"),
    "springs.axial_stiffness_N_per_m": Fittable("N/m"),
    "springs.preload_N": Fittable("N", scale=1.0),
    "cables.axial_rigidity_N": Fittable("N"),
    "station.pretension_N": Fittable("N"),
    "unit.mass_kg": Fittable("kg"),
    "cables.hole_friction_coefficient": Fittable("-", scale=0.1, high=1.0),
    "cable_motor.torque_constant_N_m_per_A": Fittable("N m/A"),
    ENCODER_OFFSETS: Fittable("m", scale=1e-3, low=-np.inf),
}
DEFAULT_FIT = (
    "cables.spool_radius_m",
    "springs.axial_stiffness_N_per_m",
    "cables.axial_rigidity_N",
    "station.pretension_N",
    "unit.mass_kg",
    "cable_motor.torque_constant_N_m_per_A",
)


@dataclass(frozen=True)
class Estimate:
    """One fitted parameter (or one cable's encoder offset)."""

    name: str
    unit: str
    prior: float
    value: float  # the prior where not identified
    standard_error: float  # NaN where not identified
    identified: bool


@dataclass(frozen=True)
class Calibration:
    """The outcome of ``calibrate``."""

    estimates: list[Estimate]
    correlations: np.ndarray  # (P, P) of the identified estimates, in their order
    singular_values: np.ndarray  # of the whitened Jacobian of every fitted parameter
    rank: int
    condition_number: float
    params: Params  # the prior with the identified values
    windows: list[Window]
    residuals_before: np.ndarray  # (W, 3m + 3): currents [A], then end point [m]
    residuals_after: np.ndarray
    evaluations: int

    @property
    def identified(self) -> list[Estimate]:
        return [e for e in self.estimates if e.identified]


def parameter_names(*, fit: list[str], num_cables: int) -> list[str]:
    """The fitted parameters' names, ``encoder_offsets`` expanded to one per cable."""
    names = []
    for name in fit:
        if name not in FITTABLE:
            raise InputError(
                f"--fit {name!r}: not a parameter calibrate fits; choose from {', '.join(FITTABLE)}"
            )
        names += (
            [f"{ENCODER_OFFSETS}[{k + 1}]" for k in range(num_cables)]
            if name == ENCODER_OFFSETS
            else [name]
        )
    return names


def calibrate(
    *,
    prior: Params,
    windows: list[Window],
    fit: list[str],
    current_noise_A: float,
    mocap_noise_m: float,
    identifiable_within: float = 0.01,
    progress: Callable[[str], None] | None = None,
    jacobian: str = "implicit",
) -> Calibration:
    """Fits ``fit`` (names of ``FITTABLE``) to the windows, starting from ``prior`` (the
    host's parameters of the run); see the module docstring. ``jacobian`` "2-point":
    scipy's forward differences of the residuals (every column a set of re-solved
    equilibria) instead of the implicit differentiation, for comparison."""
    if not windows:
        raise InputError(
            "the log has no settled window to fit: no completed step has two control cycles"
            " with every driver reporting in its last --window-s"
        )
    names = parameter_names(fit=fit, num_cables=3 * prior.chain.num_segments)
    for name in names:
        value = parameter_value(prior, name)
        if FITTABLE[_family(name)].scale is None and not value > 0.0:
            raise InputError(
                f"--fit {name}: its prior is {value:g}; a relative fit needs a prior > 0"
            )
    model = _Model(
        prior=prior, windows=windows, names=names, noise=(current_noise_A, mocap_noise_m)
    )
    x, free = model.start.copy(), list(range(len(names)))
    first = fitted = _fit(model, x, free, progress=progress, jacobian=jacobian)
    x[free] = fitted.x
    evaluations = fitted.evaluations
    held = [i for i, e in zip(free, fitted.standard_errors, strict=True) if not np.isfinite(e)]
    if held and len(held) < len(free):  # null directions: held at the prior, fitted again
        x[held] = model.start[held]
        free = [i for i in free if i not in held]
        fitted = _fit(model, x, free, progress=progress, jacobian=jacobian)
        x[free] = fitted.x
        evaluations += fitted.evaluations
    relative = fitted.standard_errors / np.array([model.reference(x, i) for i in free])
    identified = [
        i for i, e in zip(free, relative, strict=True) if e <= identifiable_within and i not in held
    ]
    shown = [free.index(i) for i in identified]
    estimates = [
        Estimate(
            name=name,
            unit=FITTABLE[_family(name)].unit,
            prior=model.value(model.start, i),
            value=model.value(x, i) if i in identified else model.value(model.start, i),
            standard_error=(
                float(fitted.standard_errors[free.index(i)] * model.step(i))
                if i in identified
                else np.nan
            ),
            identified=i in identified,
        )
        for i, name in enumerate(names)
    ]
    return Calibration(
        estimates=estimates,
        correlations=fitted.correlations[np.ix_(shown, shown)],
        singular_values=first.singular_values,
        rank=first.rank,
        condition_number=first.condition_number,
        params=model.params(x, only=identified),
        windows=windows,
        residuals_before=model.raw_residuals(model.start),
        residuals_after=model.raw_residuals(x),
        evaluations=evaluations,
    )


def _family(name: str) -> str:
    return ENCODER_OFFSETS if name.startswith(ENCODER_OFFSETS) else name


@dataclass(frozen=True)
class _Fit:
    x: np.ndarray  # the free entries
    evaluations: int
    standard_errors: np.ndarray  # of the free entries of x
    correlations: np.ndarray
    singular_values: np.ndarray
    rank: int
    condition_number: float


def _fit(
    model: _Model,
    x: np.ndarray,
    free: list[int],
    *,
    progress: Callable[[str], None] | None,
    jacobian: str,
) -> _Fit:
    """least_squares over the entries ``free`` of x, the others held; its statistics."""
    count = [0]

    def residuals(values: np.ndarray) -> np.ndarray:
        trial = x.copy()
        trial[free] = values
        count[0] += 1
        r = model.residuals(trial)
        if progress is not None:
            progress(
                f"fit of {len(free)} parameters: evaluation {count[0]}, cost {0.5 * r @ r:.6g}"
            )
        return r

    def exact_jacobian(values: np.ndarray) -> np.ndarray:
        trial = x.copy()
        trial[free] = values
        return model.jacobian(trial, indices=free)

    low, high = model.bounds()
    result = least_squares(
        residuals,
        x[free],
        jac=exact_jacobian if jacobian == "implicit" else jacobian,
        bounds=(low[free], high[free]),
        x_scale="jac",
        xtol=1e-10,
        ftol=1e-12,
        gtol=1e-10,
        max_nfev=50 * len(free),
    )
    if progress is not None:
        progress(
            f"fit of {len(free)} parameters: {count[0]} evaluations, cost {result.cost:.6g}, done"
        )
    J = result.jac
    singular = np.linalg.svd(J, compute_uv=False)
    rank = int(np.sum(singular > singular[0] * 1e-9)) if singular.size else 0
    dof = max(J.shape[0] - J.shape[1], 1)
    variance = float(result.fun @ result.fun) / dof
    covariance = variance * np.linalg.pinv(J.T @ J, rcond=1e-15)
    spread = np.sqrt(np.maximum(np.diag(covariance), 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        correlations = covariance / np.outer(spread, spread)
    return _Fit(
        x=result.x,
        evaluations=count[0],
        standard_errors=_null_aware_errors(J, spread, singular[0]),
        correlations=correlations,
        singular_values=singular,
        rank=rank,
        condition_number=float(singular[0] / singular[-1]) if singular[-1] > 0 else np.inf,
    )


def _null_aware_errors(J: np.ndarray, spread: np.ndarray, largest: float) -> np.ndarray:
    """Standard errors with every parameter in a (numerically) null direction of J made
    infinite: the data do not tell it from the others."""
    _, singular, Vt = np.linalg.svd(J, full_matrices=False)
    errors = spread.copy()
    for s, v in zip(singular, Vt, strict=True):
        if s <= largest * 1e-9:
            errors[np.abs(v) > 0.1] = np.inf
    return errors


class _Model:
    """The windows' predicted currents and end points as functions of x (the fitted
    parameters' coordinates, ``Fittable``), their residuals and Jacobian."""

    def __init__(
        self, *, prior: Params, windows: list[Window], names: list[str], noise: tuple[float, float]
    ) -> None:
        self._prior, self._windows, self._names = prior, windows, names
        self._current_noise, self._mocap_noise = noise
        self._specs = [FITTABLE[_family(name)] for name in names]
        self._priors = np.array(
            [0.0 if _family(n) == ENCODER_OFFSETS else parameter_value(prior, n) for n in names]
        )
        self.start = np.array([0.0 if spec.scale is not None else 1.0 for spec in self._specs])
        host_arm = Arm.from_params(prior)
        self._host_start = _start_payouts_m(prior, host_arm)
        self._host_spool = prior.cables.spool_radius_m
        self._seen = np.array([np.all(np.isfinite(w.p_AE_m)) for w in windows])
        self._q = [None] * len(windows)  # the last equilibria, to start from
        self._poses_x: np.ndarray | None = None  # the x they are the equilibria of

    def value(self, x: np.ndarray, i: int) -> float:
        spec = self._specs[i]
        if spec.scale is None:
            return float(self._priors[i] * x[i])
        return float(self._priors[i] + spec.scale * x[i])

    def step(self, i: int) -> float:
        """d value / d x_i."""
        spec = self._specs[i]
        return float(self._priors[i]) if spec.scale is None else spec.scale

    def reference(self, x: np.ndarray, i: int) -> float:
        """What a standard error of x_i is measured against: the value (a positive
        parameter) or the scale (one that may be 0), in x's coordinates."""
        spec = self._specs[i]
        return abs(x[i]) if spec.scale is None else 1.0

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        low, high = [], []
        for spec, prior in zip(self._specs, self._priors, strict=True):
            if spec.scale is None:
                low.append(0.2), high.append(5.0)  # a factor of 5 either way
            else:
                low.append((spec.low - prior) / spec.scale)
                high.append((spec.high - prior) / spec.scale)
        return np.array(low), np.array(high)

    def params(self, x: np.ndarray, *, only: list[int] | None = None) -> Params:
        params = self._prior
        for i, name in enumerate(self._names):
            if (only is None or i in only) and _family(name) != ENCODER_OFFSETS:
                params = with_parameter(params, name, self.value(x, i))
        return params

    def offsets_m(self, x: np.ndarray) -> np.ndarray:
        offsets = np.zeros(3 * self._prior.chain.num_segments)
        for i, name in enumerate(self._names):
            if _family(name) == ENCODER_OFFSETS:
                offsets[int(name[len(ENCODER_OFFSETS) + 1 : -1]) - 1] = self.value(x, i)
        return offsets

    def _setting(self, x: np.ndarray) -> tuple:
        """What one x fixes: the arm, the drives' current per tension, and every window's
        unstretched lengths and loads."""
        params = self.params(x)
        arm = Arm.from_params(params)
        drive = CableDriveModel.from_params(params)
        amps_per_newton = float(drive.holding_current_A(1.0))
        start = _start_payouts_m(params, arm)
        offsets = self.offsets_m(x)
        scale = params.cables.spool_radius_m / self._host_spool
        settings = [
            (
                unstretched_lengths_from_payout_m(
                    payout_m=start + (w.payouts_m - self._host_start) * scale + offsets, arm=arm
                ),
                Loads.with_hanging_mass(mass_kg=w.payload_kg),
            )
            for w in self._windows
        ]
        return arm, amps_per_newton, settings

    @staticmethod
    def _terms(arm: Arm, q: np.ndarray, u: np.ndarray, loads: Loads, w: Window) -> StaticsTerms:
        return statics_terms(
            q_rad=q,
            radius_m=w.radius_m,
            arm=arm,
            loads=loads,
            unstretched_lengths_m=u,
            cable_sliding=w.sliding,
        )

    @staticmethod
    def _outputs(terms: StaticsTerms, amps_per_newton: float) -> np.ndarray:
        """The predicted currents (3m) and end point (3) of ``terms``' pose."""
        return np.concatenate([terms.cable_tensions_N[0] * amps_per_newton, terms.pose.p_AE[0]])

    def _equilibria(self, arm, settings) -> list[np.ndarray]:
        poses = []
        for k, (w, (u, loads)) in enumerate(zip(self._windows, settings, strict=True)):
            equilibrium = forward_statics(
                arm=arm,
                radius_m=w.radius_m,
                unstretched_lengths_m=u,
                loads=loads,
                q_initial_rad=self._q[k],
                cable_sliding=w.sliding,
            )
            if not equilibrium.converged[0]:  # from the model's own start instead
                equilibrium = forward_statics(
                    arm=arm,
                    radius_m=w.radius_m,
                    unstretched_lengths_m=u,
                    loads=loads,
                    cable_sliding=w.sliding,
                )
            if not equilibrium.converged[0]:
                raise InputError(
                    f"the model has no equilibrium at the settled end of step {w.step}"
                    f" ({equilibrium.residual_N_m[0]:.2g} N m left): is the prior (params.yaml"
                    " or --scenario) this arm's?"
                )
            poses.append(equilibrium.q_rad[0])
        self._q = poses
        return poses

    def raw_residuals(self, x: np.ndarray) -> np.ndarray:
        """Predicted less measured, per window: currents [A] (3m), end point [m] (3; NaN
        without motion capture), (W, 3m + 3)."""
        arm, amps, settings = self._setting(x)
        poses = self._equilibria(arm, settings)
        self._poses_x = x.copy()
        rows = []
        for w, q, (u, loads) in zip(self._windows, poses, settings, strict=True):
            predicted = self._outputs(self._terms(arm, q, u, loads, w), amps)
            rows.append(predicted - np.concatenate([w.currents_A, w.p_AE_m]))
        return np.array(rows)

    def _whiten(self, raw: np.ndarray) -> np.ndarray:
        cables = raw.shape[-1] - 3
        currents = raw[..., :cables] / self._current_noise
        ends = raw[..., cables:][self._seen] / self._mocap_noise
        return np.concatenate([currents.reshape(-1), ends.reshape(-1)])

    def residuals(self, x: np.ndarray) -> np.ndarray:
        return self._whiten(self.raw_residuals(x))

    def jacobian(self, x: np.ndarray, *, indices: list[int]) -> np.ndarray:
        """d residuals / dx_i for the entries ``indices`` of x, by implicit differentiation
        of every window's equilibrium: at fixed q the partial derivatives dQ/dx and
        d outputs/dx (forward differences of ``statics_terms``, no solve); the equilibrium
        moves by dq = K^-1 dQ/dx dx (K the analytic stiffness at q), and the outputs are
        read at q + dq."""
        arm, amps, settings = self._setting(x)
        poses = self._q
        if self._poses_x is None or not np.array_equal(self._poses_x, x):
            poses = self._equilibria(arm, settings)
            self._poses_x = x.copy()
        h = 1e-6
        at = [
            self._terms(arm, q, u, loads, w)
            for w, q, (u, loads) in zip(self._windows, poses, settings, strict=True)
        ]
        base = [self._outputs(terms, amps) for terms in at]
        columns = []
        for i in indices:
            stepped = x.copy()
            stepped[i] += h
            arm_i, amps_i, settings_i = self._setting(stepped)
            rows = []
            for w, q, (u, loads), terms, b in zip(
                self._windows, poses, settings_i, at, base, strict=True
            ):
                moved = self._terms(arm_i, q, u, loads, w)
                dQ = moved.generalized_force_N_m[0] - terms.generalized_force_N_m[0]
                dq = np.linalg.solve(terms.stiffness_N_m_per_rad[0], dQ)
                rows.append(
                    (self._outputs(self._terms(arm_i, q + dq, u, loads, w), amps_i) - b) / h
                )
            columns.append(self._whiten(np.array(rows)))
        return np.array(columns).T


def _start_payouts_m(params: Params, arm: Arm) -> np.ndarray:
    """The pay-outs the host takes its first feedback for: straight, at unit.radius_m and
    station.pretension_N."""
    return spool_payouts_m(
        segment_bends_rad=np.zeros(2 * arm.num_segments),
        radius_m=params.unit.radius_m,
        pretension_N=params.station.pretension_N,
        arm=arm,
    )


def parameter_value(params: Params, name: str) -> float:
    """The value of the parameter at ``name`` ("section.field")."""
    section, field = name.split(".")
    return float(getattr(getattr(params, section), field))


def with_parameter(params: Params, name: str, value: float) -> Params:
    """``params`` with the parameter at ``name`` ("section.field") set to ``value``."""
    section, field = name.split(".")
    return replace(params, **{section: replace(getattr(params, section), **{field: value})})
