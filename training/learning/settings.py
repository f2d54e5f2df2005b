"""Training settings: one frozen dataclass per method (defaults sized for a 2-core CPU), per-game presets, CLI flags.

A method's defaults are its class defaults; a game changes them by declaring ``learning_presets: ClassVar[dict]``,
``{method: {field: value}}`` (e.g. EL's level range), which :meth:`Common.preset` applies.

>>> settings = HybridSettings.preset("intersection")
>>> dataclasses.replace(settings, activation="relu")
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import typing

#: field -> (least value, whether the least value itself is allowed); every method's counts, sizes and rates
LIMITS: dict[str, tuple[float, bool]] = {
    "iterations": (1, True), "pretrain_iterations": (0, True), "batch_size": (1, True), "collocation_size": (1, True),
    "initial_batch_size": (1, True), "stages": (1, True), "checkpoint_every": (1, True), "log_every": (1, True),
    "learning_rate": (0.0, False),
    "final_learning_rate": (0.0, True), "value_scale": (0.0, False), "input_frequency": (0.0, False),
    "costate_reference": (0.0, False), "initial_slope": (0.0, False), "growth_fraction": (0.0, True),
    "value_weight": (0.0, True), "costate_weight": (0.0, True), "boundary_weight": (0.0, True),
    "residual_weight": (0.0, True), "constraint_weight": (0.0, True), "feasibility_weight": (0.0, True),
    "order_weight": (0.0, True), "order_margin": (0.0, True), "initial_weight": (0.0, True),
    "absent_weight": (0.0, True), "absent_margin": (0.0, True),
    "costate_head_weight": (0.0, True), "initial_costate_head_weight": (0.0, True), "control_head_weight": (0.0, True),
    "near_share": (0.0, True), "near_fraction": (0.0, False),
}


#: norms of the boundary losses (training.learning.losses.reduce)
BOUNDARY_NORMS = ("l1", "l2")


def _check_limit(name: str, value) -> None:
    least, inclusive = LIMITS[name]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or (
            value < least or (value == least and not inclusive)):
        bound = f">= {least:g}" if inclusive else f"> {least:g}"
        raise ValueError(f"{name} (--{name.replace('_', '-')}) must be a number {bound}, got {value!r}")


@dataclasses.dataclass(frozen=True)
class Common:
    """Network and optimiser fields shared by every method."""

    method: typing.ClassVar[str] = ""  # the method's name (training.learning.methods.METHODS), games' preset key

    hidden: tuple[int, ...] = (64, 64, 64)  # hidden layer widths
    structure: str | None = None  # how one network serves both players (controllers.network; None: its default)
    activation: str = "tanh"  # tanh, relu, sin or gelu
    adaptive: bool = False  # Jagtap adaptive activation (learnable slope)
    input_frequency: float = 1.0  # w0 of the first layer, phi(w0 (W z + b)) (sin: times SIREN's 30); tanh: see README
    value_scale: float = 100.0  # network output multiplier (cost units per unit output)
    terminal_form: bool = False  # V = g + (tau / T) * scale * N: terminal condition exact (improvement)
    learning_rate: float = 1e-3  # Adam step size at the start
    final_learning_rate: float = 1e-5  # cosine decay target ("cosine" schedule)
    schedule: str = "cosine"  # "cosine" or "constant" (the paper's fixed rate)
    checkpoint_every: int = 2000  # most iterations between atomic checkpoints (a run saves at least ten times)
    log_every: int = 100  # iterations between CSV log rows

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            if field.name in LIMITS and getattr(self, field.name) is not None:
                _check_limit(field.name, getattr(self, field.name))
        if not self.hidden or any(isinstance(width, bool) or not isinstance(width, int) or width < 1
                                  for width in self.hidden):
            raise ValueError(f"hidden (--hidden) must be one or more layer widths >= 1, got {self.hidden!r}")
        norm = getattr(self, "boundary_norm", "l1")
        if norm not in BOUNDARY_NORMS:
            raise ValueError(f"boundary_norm (--boundary-norm) must be one of {BOUNDARY_NORMS}, got {norm!r}")

    def learning_rate_at(self, iteration: int, total: int) -> float:
        """Learning rate of ``iteration`` out of ``total`` under the schedule."""
        import math

        if self.schedule == "constant":
            return self.learning_rate
        if self.schedule != "cosine":
            raise ValueError(f"unknown schedule {self.schedule!r}; choose 'cosine' or 'constant'")
        progress = min(1.0, iteration / max(1, total))
        return self.final_learning_rate + 0.5 * (self.learning_rate - self.final_learning_rate) * (
            1 + math.cos(math.pi * progress)
        )

    @classmethod
    def preset(cls, game):
        """This method's settings for ``game`` (an object or a registered name): the class defaults with what the
        game declares for this method in its ``learning_presets`` (none: the defaults)."""
        from hjgames_env.games import make_game

        declared = getattr(type(make_game(game) if isinstance(game, str) else game), "learning_presets", {})
        return cls(**declared.get(cls.method, {}))

    @classmethod
    def tiny(cls):
        """A few iterations on small batches (smoke tests)."""
        sizes = {"iterations": 6, "pretrain_iterations": 3, "batch_size": 16, "collocation_size": 16,
                 "stages": 2, "checkpoint_every": 4, "log_every": 2, "hidden": (8, 8)}
        names = {field.name for field in dataclasses.fields(cls)}
        return cls(**{key: value for key, value in sizes.items() if key in names})


@dataclasses.dataclass(frozen=True)
class SupervisedSettings(Common):
    """SL: |V_hat - V| + C2 ||dV_hat/dx - lambda|| on BVP trajectory points."""

    method: typing.ClassVar[str] = "sl"
    learning_rate: float = 2e-3
    iterations: int = 10000
    batch_size: int = 512  # trajectory points per step
    value_weight: float = 1.0  # C_value
    costate_weight: float = 1.0  # C2
    costate_loss: bool = True  # include the costate term (ablation switch)
    costate_normalisation: str = "none"  # "none" (paper: plain norm), "std" (each component / its spread), or
    # "relative" (a point's error / max(1, ||lambda|| / costate_reference))
    costate_reference: float | None = None  # "relative": costate norm beyond which errors count relative
    # (None: the game's costate_reference)


@dataclasses.dataclass(frozen=True)
class PinnSettings(Common):
    """Vanilla PINN (DeepReach curriculum): boundary pretraining, then the tau-window grows from 0 to T."""

    method: typing.ClassVar[str] = "pinn"
    pretrain_iterations: int = 2000  # boundary-only steps at tau = 0
    iterations: int = 20000  # residual + boundary steps after pretraining
    growth_fraction: float = 0.8  # share of ``iterations`` over which the window reaches T
    collocation_size: int = 1024  # uniform samples of X_HJ x [0, window] per step
    collocation_domain: str = "hj"  # game domain(s) of the residual and boundary samples, e.g. "hj" or "hj+xp"
    boundary_weight: float = 1.0  # C1
    residual_weight: float = 1.0  # weight of the L1 HJI residual
    boundary_norm: str = "l1"  # l1 or l2


@dataclasses.dataclass(frozen=True)
class HybridSettings(Common):
    """HL: SL pretraining, then SL + PINN losses together with the growing tau-window."""

    method: typing.ClassVar[str] = "hl"
    learning_rate: float = 2e-3
    pretrain_iterations: int = 10000  # supervised-only steps
    iterations: int = 3000  # supervised + residual + boundary steps
    growth_fraction: float = 0.5
    batch_size: int = 512
    collocation_size: int = 512
    collocation_domain: str = "hj"  # game domain(s) of the residual and boundary samples, e.g. "hj" or "hj+xp"
    value_weight: float = 1.0
    costate_weight: float = 1.0
    costate_loss: bool = True
    costate_normalisation: str = "none"  # "none" (paper: plain norm), "std" (each component / its spread), or
    # "relative" (a point's error / max(1, ||lambda|| / costate_reference))
    costate_reference: float | None = None  # "relative": costate norm beyond which errors count relative
    # (None: the game's costate_reference)
    boundary_weight: float = 1.0
    residual_weight: float = 0.01  # weight of the L1 HJI residual next to the supervised terms
    boundary_norm: str = "l1"


@dataclasses.dataclass(frozen=True)
class BranchSettings(SupervisedSettings):
    """Branch SL: a head per interaction class on its BVP trajectories, feasibility BCE, initial-state order hinge
    (``control="costate"``: a costate head per class on the same points, the controls' source); with
    ``residual_weight > 0`` an HL phase: after ``pretrain_iterations``, each head's HJI residual (weighted by its
    class's feasibility) and boundary loss join on collocation points (the fields and defaults of HL's)."""

    method: typing.ClassVar[str] = "branch"
    structure: str | None = "joint"  # each head's structure (a class head is not player-symmetric)
    feasibility_hidden: tuple[int, ...] = (32, 32)  # hidden widths of the feasibility network
    feasibility_weight: float = 1.0  # C_f
    order_weight: float = 0.0  # C_o of the hinge max(0, T_selected - T_other + order_margin) at initial states
    order_margin: float = 0.0  # cost units
    absent_weight: float = 0.0  # C_a of the hinge max(0, T*_selected + absent_margin - T_k) where class k has no
    # equilibrium (along the selected trajectories; T* the BVP's total), so an absent class's head cannot undercut
    absent_margin: float = 0.0  # cost units
    initial_weight: float = 0.0  # C_0: each head's supervised loss again on its class's initial states (tau = T)
    initial_batch_size: int | None = None  # points per head of the C_0 terms' minibatch (None: batch_size)
    near_share: float = 0.0  # share of each head's trajectory minibatch drawn from its points nearest the collision
    # set (0: every point alike), the rest from all its points
    near_fraction: float = 0.2  # the share of each head's trajectory points, lowest collision margin first, that
    # count as near
    control: str = "gradient"  # the control costate: "gradient" (dV_k/dx) or "costate" (a costate head per class)
    costate_head_weight: float = 1.0  # C_p of the costate heads' mean ||p_k - lambda^k|| (control "costate")
    control_head_weight: float = 0.0  # C_u of the costate heads' mean |u*(x, p_k) - u*(x, lambda^k)|: the controls
    # they give against the equilibrium's, on the same points (control "costate"; 0: off)
    collision_free_branches: bool = False  # a class whose equilibrium collides counts as having none (off its
    # head's points, labelled infeasible), so no head learns the penalty's values
    colliding_heads: bool = False  # a second head per class (k + C) for its colliding equilibria, so no head
    # averages the penalty's values with a clean passage's and the argmin selects a colliding one where the BVP does
    colliding_margin: float = 0.0  # the selection's: cost added to a colliding head's total in the argmin (not
    # used in training; stored in the checkpoint; may change on resume, as the threshold)
    clean_controls: bool = False  # the selection's: a colliding head's controls from its class's clean costate head
    hysteresis: float = 0.0  # the closed loop's: keep the previous class while within this cost of the argmin (not
    # used in training; stored in the checkpoint; may change on resume)
    initial_costate_head_weight: float | None = None  # the costate heads' term on the initial states (None: C_0 C_p;
    # 0: C_0 weighs the value heads alone)
    feasibility_threshold: float = 0.5  # the selection's: class k is feasible where sigmoid(logit k) exceeds it (not
    # used in training; stored in the checkpoint; may change on resume, which exports with the new value)
    # HL phase (off by default: residual_weight 0 is pure branch SL; total steps pretrain_iterations + iterations)
    pretrain_iterations: int = 0  # supervised-only steps before the residual starts (--init a branch SL run: 0)
    residual_weight: float = 0.0  # weight of each head's feasibility-weighted L1 HJI residual (HL: 0.01)
    growth_fraction: float = HybridSettings.growth_fraction
    collocation_size: int = HybridSettings.collocation_size
    collocation_domain: str = HybridSettings.collocation_domain
    boundary_weight: float = HybridSettings.boundary_weight  # C1 of every head's V_k(x, 0) = g(x)
    boundary_norm: str = HybridSettings.boundary_norm

    def __post_init__(self) -> None:
        super().__post_init__()
        from controllers.branch import (CONTROLS, check_clean_controls, check_colliding_margin,
                                        check_feasibility_threshold, check_hysteresis)

        if self.control not in CONTROLS:
            raise ValueError(f"control (--control) must be one of {CONTROLS}, got {self.control!r}")
        check_feasibility_threshold(self.feasibility_threshold)
        check_colliding_margin(self.colliding_margin, self.colliding_heads)
        check_clean_controls(self.clean_controls, self.colliding_heads)
        check_hysteresis(self.hysteresis)
        for name in ("near_share", "near_fraction"):
            if getattr(self, name) > 1:
                raise ValueError(f"{name} (--{name.replace('_', '-')}) is a share of points, at most 1, got "
                                 f"{getattr(self, name)!r}")
        if self.control_head_weight > 0 and self.control != "costate":
            raise ValueError("control_head_weight (--control-head-weight) fits the costate heads' controls: it needs "
                             "--control costate")
        if self.colliding_heads and self.collision_free_branches:
            raise ValueError("colliding_heads (--colliding-heads) gives colliding equilibria their own heads and "
                             "collision_free_branches (--collision-free-branches) drops them: choose one")


@dataclasses.dataclass(frozen=True)
class HardeningSettings(PinnSettings):
    """VH: PINN whose penalty slope gamma rises in warm-started stages (geometric from ``initial_slope``)."""

    method: typing.ClassVar[str] = "vh"
    stages: int = 10  # hardening stages, each ``iterations // stages`` steps
    initial_slope: float = 0.05  # gamma of the first stage; the last stage uses the game's own slope
    # constant learning rate (as the authors'): a cosine decay leaves the last, hardest stages too small a rate to
    # remove the soft stages' bias (comparison: results/intersection/README.md)
    schedule: str = "constant"


@dataclasses.dataclass(frozen=True)
class EpigraphSettings(Common):
    """EL: A/B networks, V_hat = max(A, B - z) with z sampled in ``level_range``; hard constraint c."""

    method: typing.ClassVar[str] = "el"
    pretrain_iterations: int = 2000  # boundary pins only (plus the supervised terms when data is given)
    iterations: int = 20000
    growth_fraction: float = 0.8
    collocation_size: int = 1024
    collocation_domain: str = "hj"  # game domain(s) of the residual and boundary samples, e.g. "hj" or "hj+xp"
    boundary_weight: float = 1.0
    residual_weight: float = 0.1
    boundary_norm: str = "l1"
    level_low: float = -1.05e-4  # z_min (paper, case 1; a game may declare its own in learning_presets["el"])
    level_high: float = 300.0  # z_max
    costate_loss: bool = False  # with data: also supervise dB/dx on the BVP costates (paper §V-B variant)
    costate_weight: float = 1.0
    value_weight: float = 1.0  # with data: |B - V| on the BVP values
    constraint_weight: float = 1.0  # with data: |A - max_{s >= t} c(x(s))| on the BVP trajectories
    batch_size: int = 512


def settings_for(method: str, game):
    """The preset settings of ``method`` for ``game``, an object or a name (its ``SETTINGS``,
    :data:`training.learning.methods.METHODS`)."""
    from training.learning.methods import method_module

    return method_module(method).SETTINGS.preset(game)


# --- command-line flags generated from the fields ------------------------------------------------------------------


def _parser_for(annotation):
    if isinstance(annotation, str) and annotation.endswith(" | None"):
        annotation = annotation[: -len(" | None")]
    if annotation in ("bool", bool):
        return lambda text: {"true": True, "1": True, "yes": True, "false": False, "0": False, "no": False}[
            text.lower()]
    if annotation in ("int", int):
        return int
    if annotation in ("float", float):
        return float
    if "tuple" in str(annotation):
        return lambda text: tuple(int(item) for item in text.split(","))
    return str


def add_settings_arguments(parser: argparse.ArgumentParser) -> None:
    """``--field-name`` flags for every field of every method's settings (default: keep the preset)."""
    from training.learning.methods import METHODS

    seen = {}
    for module in METHODS.values():
        for field in dataclasses.fields(module.SETTINGS):
            seen.setdefault(field.name, field)
    group = parser.add_argument_group("settings (override the method's preset for the game)")
    for name, field in seen.items():
        group.add_argument("--" + name.replace("_", "-"), dest="setting_" + name, type=_parser_for(field.type),
                           default=None, metavar=str(field.type).replace("'", ""), help=f"(default: preset)")


def settings_from_arguments(method: str, game, args: argparse.Namespace):
    """The preset for (method, game) with the flags that were given applied; an inapplicable flag is an error."""
    settings = settings_for(method, game)
    names = {field.name for field in dataclasses.fields(settings)}
    changes = {}
    for key, value in vars(args).items():
        if key.startswith("setting_") and value is not None:
            name = key[len("setting_"):]
            if name not in names:
                raise ValueError(f"--{name.replace('_', '-')} does not apply to method {method!r}")
            changes[name] = value
    return dataclasses.replace(settings, **changes)
