"""Training of one grasp-quality network as the thesis (§4.5.2): an evolutionary initialisation of
the weights, then a quasi-Newton method on the mean squared error.

:class:`GraspQualityRegressor` is a scikit-learn estimator (``fit(X, y)``, ``predict(X)``,
``random_state``; ``sklearn.base.clone`` and ``cross_val_score`` apply):

1. the inputs are standardised (scikit-learn's ``StandardScaler``, fitted on the training rows —
   OpenNN scales its inputs by mean and standard deviation too);
2. **evolutionary initialisation**: ``population`` random networks (Glorot-uniform weights) evolve
   for ``generations`` generations; fitness is the mean squared error on ``fitness_rows`` training
   rows drawn once per fit (all rows when fewer). Each generation keeps the ``elite`` best networks
   and fills the rest with children of tournament-selected parents (tournaments of
   ``tournament`` networks), by intermediate recombination (every weight drawn on the line through
   the parents' weights, extended by 25 % past either parent) and Gaussian mutation (each weight,
   with probability ``mutation_rate`` (default ``1 / n_params``), moved by N(0, ``mutation_std``)).
   The whole population is evaluated as batched matrix products (:func:`.networks.forward`);
3. **quasi-Newton**: ``torch.optim.LBFGS`` (strong-Wolfe line search) from the best network, full
   batch, for ``iterations`` iterations (fewer when the gradient or the change vanishes).

Everything random comes from ``random_state`` (a ``torch.Generator`` and a numpy ``Generator``);
with ``torch.set_num_threads(1)`` two fits with the same seed give the same weights.
``loss_curve_`` holds the training RMSE after each quasi-Newton iteration (Figure 18),
``generation_loss_`` the best fitness (RMSE on the fitness rows) of each generation.
"""

from __future__ import annotations

import io
import math
import time
from dataclasses import asdict, dataclass

import numpy as np

from sklearn.base import BaseEstimator, RegressorMixin

from icrcage.config import yaml_field
from icrcage.errors import UserError

from . import networks


@dataclass
class TrainSettings:
    """The training parameters (config ``learn.train``). A field left out takes its value from
    config/learn/default.yaml (:func:`icrcage.config.section_defaults`), the only place the
    defaults are written; :class:`.settings.TrainSection` holds their types and ranges."""

    generations: int = yaml_field("learn.train.generations")
    population: int = yaml_field("learn.train.population")
    elite: int = yaml_field("learn.train.elite")
    tournament: int = yaml_field("learn.train.tournament")
    mutation_rate: float | None = yaml_field("learn.train.mutation_rate")  # None: 1 / n_params
    mutation_std: float = yaml_field("learn.train.mutation_std")
    fitness_rows: int = yaml_field("learn.train.fitness_rows")
    iterations: int = yaml_field("learn.train.iterations")
    history_size: int = yaml_field("learn.train.history_size")
    dtype: str = yaml_field("learn.train.dtype")

    def check(self, prefix: str = "learn.train") -> None:
        """UserError (one line naming the key) for an impossible value (the section's schema)."""
        from .settings import TrainSection

        TrainSection.check(asdict(self), prefix)

    @classmethod
    def from_section(cls, section: dict | None, prefix: str = "learn.train") -> TrainSettings:
        """The settings of ``section`` (a ``learn.train`` mapping; keys left out from the YAML)."""
        section = dict(section or {})
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(section) - known)
        if unknown:
            raise UserError(f"{prefix}: unknown key(s) {', '.join(unknown)} "
                            f"(known: {', '.join(sorted(known))})")
        s = cls(**section)
        s.check(prefix)
        return s


class GraspQualityRegressor(RegressorMixin, BaseEstimator):
    """A network of one of the 14 structures, trained as the thesis; predicts qualities in [0, 1].

    A scikit-learn estimator: the parameters are stored as given and checked by :meth:`fit`
    (``sklearn.base.clone``, ``cross_val_score`` and the model-selection helpers apply);
    ``score`` is R² (:class:`sklearn.base.RegressorMixin`).

    Parameters
    ----------
    structure : str, optional
      ``N_t1`` ... ``N_m20d`` (:data:`.networks.STRUCTURES`); None: ``learn.best`` of
      config/learn/default.yaml.
    settings : TrainSettings, optional
      None: ``learn.train`` of config/learn/default.yaml.
    random_state : int, optional
      The seed of everything random in a fit; None: ``learn.seed`` of config/learn/default.yaml.

    Fitted attributes: ``structure_``, ``settings_``, ``random_state_``, ``n_features_in_``,
    ``scaler_``, ``params_``, ``loss_curve_``, ``generation_loss_``, ``n_iter_``, ``fit_time_s_``.
    """

    def __init__(self, structure: str | None = None, settings: TrainSettings | None = None,
                 random_state: int | None = None):
        self.structure = structure
        self.settings = settings
        self.random_state = random_state

    # ---- fit ------------------------------------------------------------------------------

    def fit(self, X, y) -> GraspQualityRegressor:
        """Train on ``X`` (n, n_features) float and ``y`` (n,) float in [0, 1]; returns self."""
        import torch
        from sklearn.preprocessing import StandardScaler

        X, y = _check_xy(X, y)
        self.settings_ = self.settings if self.settings is not None else TrainSettings()
        self.settings_.check()
        if self.structure is None or self.random_state is None:
            from icrcage.config import section_defaults

            learn = section_defaults("learn")
        name = self.structure if self.structure is not None else learn["best"]
        self.structure_ = networks.structure(name)
        seed = self.random_state if self.random_state is not None else learn["seed"]
        self.random_state_ = int(seed)
        dtype = getattr(torch, self.settings_.dtype)
        self.n_features_in_ = X.shape[1]
        self.scaler_ = StandardScaler().fit(X)
        x = torch.as_tensor(self.scaler_.transform(X), dtype=dtype)
        t = torch.tensor(y, dtype=dtype)  # a copy: y may be a read-only view (pandas)
        gen = torch.Generator().manual_seed(self.random_state_)
        rng = np.random.default_rng(self.random_state_)
        t0 = time.perf_counter()
        best, self.generation_loss_ = self._evolve(x, t, gen, rng, dtype)
        t1 = time.perf_counter()
        self.params_, self.loss_curve_ = self._quasi_newton(best, x, t)
        self.n_iter_ = len(self.loss_curve_)
        self.fit_time_s_ = {"evolution": t1 - t0, "quasi_newton": time.perf_counter() - t1}
        return self

    def _evolve(self, x, t, gen, rng, dtype):
        """The best network after the evolutionary initialisation, and the best RMSE per generation."""
        import torch

        s, st = self.settings_, self.structure_
        n = x.shape[0]
        rows = rng.choice(n, size=s.fitness_rows, replace=False) if n > s.fitness_rows else None
        xf = x if rows is None else x[torch.as_tensor(rows)]
        tf = t if rows is None else t[torch.as_tensor(rows)]
        pop = networks.init_population(st, x.shape[1], s.population, gen, dtype)
        n_params = pop.shape[1]
        rate = s.mutation_rate if s.mutation_rate is not None else 1.0 / n_params
        history = []
        with torch.no_grad():
            fitness = _population_mse(st, pop, xf, tf)
            for _ in range(s.generations):
                order = torch.argsort(fitness)
                history.append(math.sqrt(float(fitness[order[0]])))
                n_child = s.population - s.elite
                parents = []
                for _k in range(2):  # two tournaments per child
                    entrants = torch.randint(0, s.population, (n_child, s.tournament), generator=gen)
                    winner = torch.gather(entrants, 1, torch.argmin(fitness[entrants], 1, keepdim=True))
                    parents.append(pop[winner.squeeze(1)])
                u = torch.rand((n_child, n_params), generator=gen, dtype=dtype) * 1.5 - 0.25
                children = parents[0] + u * (parents[1] - parents[0])
                mutate = torch.rand((n_child, n_params), generator=gen, dtype=dtype) < rate
                noise = torch.randn((n_child, n_params), generator=gen, dtype=dtype) * s.mutation_std
                children = children + mutate * noise
                elite = pop[order[: s.elite]]
                child_fitness = _population_mse(st, children, xf, tf)
                pop = torch.cat([elite, children])
                fitness = torch.cat([fitness[order[: s.elite]], child_fitness])
            best = pop[torch.argmin(fitness)].clone()
        return best, history

    def _quasi_newton(self, start, x, t):
        """L-BFGS from ``start``; returns the weights and the training RMSE after each iteration."""
        import torch

        s, st = self.settings_, self.structure_
        w = start.clone().requires_grad_(True)
        if s.iterations == 0:
            return w.detach(), []
        tolerance_grad, tolerance_change = lbfgs_tolerances(w.dtype)
        opt = torch.optim.LBFGS([w], lr=1.0, max_iter=s.iterations, max_eval=s.iterations * 5 // 4 + 25,
                                history_size=s.history_size, line_search_fn="strong_wolfe",
                                tolerance_grad=tolerance_grad, tolerance_change=tolerance_change)
        best_of_iter: dict[int, float] = {}
        # the points evaluated by the latest iteration's line search: (weights, loss) pairs, so
        # that the loss at the final weights is read back instead of computed by one more
        # full-batch forward pass (the same weights give the same float32 loss bit for bit)
        evaluated: list[tuple[object, float]] = []

        def closure():
            opt.zero_grad()
            loss = torch.mean((networks.forward(st, w, x) - t) ** 2)
            loss.backward()
            # LBFGS counts an iteration before its line search: the evaluations of iteration k's
            # search are made with n_iter == k, and the point it accepts is the lowest of them.
            k = opt.state[w].get("n_iter", 0)
            value = float(loss.detach())
            if k > 0:
                if k not in best_of_iter:
                    evaluated.clear()
                best_of_iter[k] = min(value, best_of_iter.get(k, math.inf))
            evaluated.append((w.detach().clone(), value))
            return loss

        opt.step(closure)
        final = next((v for p, v in reversed(evaluated) if torch.equal(p, w.detach())), None)
        if final is None:  # not a point of the last line search: evaluate it
            with torch.no_grad():
                final = float(torch.mean((networks.forward(st, w, x) - t) ** 2))
        curve = [math.sqrt(best_of_iter[k]) for k in sorted(best_of_iter)]
        if curve:
            curve[-1] = math.sqrt(final)
        return w.detach(), curve

    # ---- predict --------------------------------------------------------------------------

    def predict(self, X) -> np.ndarray:
        """Quality of each row of ``X`` (n, n_features): (n,) float64 in [0, 1]."""
        import torch

        if not hasattr(self, "params_"):
            raise UserError("GraspQualityRegressor: call fit before predict")
        X = _check_x(X)
        if X.shape[1] != self.n_features_in_:
            raise UserError(f"GraspQualityRegressor: {X.shape[1]} features, fitted with "
                            f"{self.n_features_in_}")
        x = torch.as_tensor(self.scaler_.transform(X), dtype=self.params_.dtype)
        with torch.no_grad():
            return networks.forward(self.structure_, self.params_, x).numpy().astype(np.float64)

    # ---- files ----------------------------------------------------------------------------

    def to_bytes(self, features: list[str] | None = None) -> bytes:
        """The fitted model as a ``torch.save`` file: weights, scaler, structure, settings."""
        import torch

        buf = io.BytesIO()
        torch.save({
            "structure": self.structure_.name, "random_state": self.random_state_,
            "settings": asdict(self.settings_), "features": list(features or []),
            "params": self.params_, "scaler_mean": self.scaler_.mean_,
            "scaler_scale": self.scaler_.scale_, "loss_curve": self.loss_curve_,
        }, buf)
        return buf.getvalue()

    @classmethod
    def from_bytes(cls, data: bytes) -> GraspQualityRegressor:
        """A fitted model from :meth:`to_bytes`."""
        import torch
        from sklearn.preprocessing import StandardScaler

        d = torch.load(io.BytesIO(data), weights_only=False)
        model = cls(structure=d["structure"], settings=TrainSettings(**d["settings"]),
                    random_state=d["random_state"])
        model.settings_, model.random_state_ = model.settings, model.random_state
        model.structure_ = networks.structure(d["structure"])
        model.params_ = d["params"]
        model.scaler_ = StandardScaler()
        model.scaler_.mean_, model.scaler_.scale_ = d["scaler_mean"], d["scaler_scale"]
        model.scaler_.var_ = model.scaler_.scale_ ** 2
        model.scaler_.n_features_in_ = len(model.scaler_.mean_)
        model.n_features_in_ = len(model.scaler_.mean_)
        model.loss_curve_ = d["loss_curve"]
        model.features_ = d["features"]
        return model


def set_torch_threads(threads: int) -> None:
    """Train with ``threads`` torch threads (``learn.threads``; 1 gives bit-identical refits)."""
    import torch

    torch.set_num_threads(int(threads))


def lbfgs_tolerances(dtype) -> tuple[float, float]:
    """L-BFGS's stopping tolerances ``(tolerance_grad, tolerance_change)`` for weights and losses
    of ``dtype`` (a torch floating dtype): its smallest positive normal number, so that a fit stops
    early only when nothing changes any more at that dtype's resolution — the loss repeats
    exactly, the step is zero or the gradient is zero — and otherwise runs ``iterations``
    iterations (the thesis's 250).

    Why not a tolerance above the resolution: torch compares both the loss change and the
    largest weight step with one absolute ``tolerance_change``, while the resolution of a loss
    is relative (a float32 mean squared error of 1e-3 moves in steps of about 1e-10, one of 1e-5
    in steps of about 1e-12): any absolute value large enough to mean "rounding noise" at the
    start of a fit stops fits that still make real progress at their end (measured: 40 % higher
    final RMSE on a small synthetic set). The fixed 1e-14 and 1e-10 used before lay below
    float32's resolution, so they acted as the same exact-stall test for every loss above
    about 1.2e-7 (all of this project's): float32 fits are bit for bit as before.
    """
    import torch

    tiny = float(torch.finfo(dtype).tiny)
    return tiny, tiny


def _population_mse(struct, pop, x, t):
    """(P,) mean squared error of each network of ``pop`` (P, n_params) on ``x``, ``t``."""
    import torch

    return torch.mean((networks.forward(struct, pop, x) - t) ** 2, dim=1)


def _check_x(X) -> np.ndarray:
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 2 or X.shape[1] < 1:
        raise UserError(f"features: expected an (n, n_features) array, got shape {X.shape}")
    if not np.isfinite(X).all():
        raise UserError("features: NaN or infinite values")
    return X


def _check_xy(X, y) -> tuple[np.ndarray, np.ndarray]:
    X = _check_x(X)
    y = np.asarray(y, dtype=np.float64)
    if y.shape != (X.shape[0],):
        raise UserError(f"labels: expected shape ({X.shape[0]},), got {y.shape}")
    if X.shape[0] < 2:
        raise UserError(f"features: {X.shape[0]} rows, at least 2 are needed to train")
    if not np.isfinite(y).all() or (y < 0).any() or (y > 1).any():
        raise UserError("labels: expected finite qualities in [0, 1]")
    return X, y
