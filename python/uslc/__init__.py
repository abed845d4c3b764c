"""uslc: tune the PID controller of a plant without its model (docs/PYTHON.md).

numpy arrays go in and out; the GIL is released while the library simulates and tunes.
Bad input raises ValueError, any other failure uslc.Error, with the messages of the CLI.
"""

import os
from collections import namedtuple

from . import _core
from ._core import Error

__all__ = ["Case", "Error", "Gains", "Policy", "StepResult", "TuneResult", "case_for_plant", "step", "tune"]

#: PID gains: C(s) = kp + ki/s + kd*n*s/(s+n).
Gains = namedtuple("Gains", "kp ki kd n")


def _polynomial(coefficients, what):
    values = [float(c) for c in coefficients]
    if not values:
        raise ValueError(f"plant: the {what} has no coefficients")
    degree = len(values) - 1
    return "+".join(f"({c!r})*s^{degree - k}" for k, c in enumerate(values))


def _plant_text(plant):
    """A transfer function as text: the string itself, or (num, den) with coefficients in
    descending powers of s (as scipy.signal and python-control write them), exactly."""
    if isinstance(plant, str):
        return plant
    try:
        num, den = plant
    except (TypeError, ValueError):
        raise ValueError("plant: expected a transfer function string or (num, den), got "
                         f"{type(plant).__name__}") from None
    return f"({_polynomial(num, 'numerator')})/({_polynomial(den, 'denominator')})"


class StepResult:
    """One step experiment: arrays t, r, y, u, e, and the indicators of `uslc step --json`
    (standard, paper, iae, ise, itae, itse, energy, peak_u, cost, diverged) as attributes and
    in the dict `indicators`."""

    __slots__ = ("indicators", "t", "r", "y", "u", "e")

    def __init__(self, indicators, t, r, y, u, e):
        self.indicators, self.t, self.r, self.y, self.u, self.e = indicators, t, r, y, u, e

    def __getattr__(self, name):  # only for names that are not slots: the indicators
        try:
            return self.indicators[name]
        except KeyError:
            raise AttributeError(name) from None

    def __repr__(self):
        return f"<uslc.StepResult {len(self.t)} samples, cost {self.cost!r}>"


def step(plant, pid=(1.0, 0.0, 0.0), *, duration=10.0, ts=0.001, mode="continuous",
         amplitude=1.0, band=0.02, open_loop=False):
    """One closed-loop (or open-loop) step experiment, as `uslc step` runs it.

    plant: a transfer function string ("exp(-2*s)/(10*s+1)") or (num, den).
    pid: (kp, ki, kd) or (kp, ki, kd, n), n defaulting to 100 rad/s.
    """
    return StepResult(*_core.step(_plant_text(plant), [] if open_loop else pid, duration, ts,
                                  mode, amplitude, band, open_loop))


class TuneResult:
    """A tune's result: the fields of `uslc tune --json` (converted, stop_reason, cycles,
    experiments, initial, best, max_overshoot_during_learning, relearn_events, verification,
    summary, history; and probe, experiments_with_probe for a case derived from the plant), the
    learned `gains` and their `cost`, and `responses`: one dict of t, r, y, u arrays per
    experiment, in the order of `history`."""

    def __init__(self, raw):
        self.responses = raw.pop("responses")
        #: the result exactly as `uslc tune --json` prints it (non-finite numbers as None)
        self.json = raw
        for key, value in raw.items():
            setattr(self, key, value)
        self.gains = Gains(**self.best["gains"])
        self.cost = self.best["cost"]
        self.initial_gains = Gains(**self.initial["gains"])
        self.initial_cost = self.initial["cost"]

    @property
    def learned_response(self):
        """The response of the learned gains (the last accepted learning experiment)."""
        best = 0
        for k, cycle in enumerate(self.history):
            if cycle["accepted"] and cycle["phase"] != "monitor":
                best = k
        return self.responses[best]

    def __repr__(self):
        return (f"<uslc.TuneResult gains={tuple(self.gains)} cost={self.cost!r} "
                f"after {self.experiments} experiments, stop: {self.stop_reason}>")


def _tune_options(method, seed, policy, plant_function, on_cycle, probe=None):
    options = _core._TuneOptions()
    options.probe = probe
    options.method, options.seed = method, seed
    options.policy = None if policy is None else os.fspath(policy)
    if plant_function is not None and not callable(plant_function):
        raise ValueError("plant: expected a callable f(gains, experiment) -> (t, y, u)")
    options.plant_function, options.on_cycle, options.gains_type = plant_function, on_cycle, Gains
    return options


class Case:
    """A tuning case (docs/CASES.md), read and checked as the CLI reads case files."""

    def __init__(self, core_case, probe=None):
        self._case = core_case
        self._probe = probe  # the open-loop probe the case was derived from (case_for_plant)

    @staticmethod
    def from_toml(path_or_text):
        """A case from a file or from TOML text. A str holding a newline, '=' or '[' is text;
        otherwise (and for os.PathLike) it is a path, looked up as `uslc tune` does (the
        working directory, then the installed or source tree's data folder: "cases/g1-paper.toml"
        works from anywhere)."""
        if isinstance(path_or_text, str) and any(c in path_or_text for c in "\n=["):
            return Case(_core.case_from_toml(path_or_text, True))
        return Case(_core.case_from_toml(os.fspath(path_or_text), False))

    name = property(lambda self: self._case.name)
    description = property(lambda self: self._case.description)
    source = property(lambda self: self._case.source)
    transfer_function = property(lambda self: self._case.transfer_function)
    gains = property(lambda self: Gains(*self._case.gains), doc="the initial gains")
    method = property(lambda self: self._case.method)

    def tune(self, *, method=None, seed=None, policy=None, plant=None, on_cycle=None):
        """Tunes the case as `uslc tune CASE [--method M] [--seed S] [--policy FILE]` does; with
        plant=f(gains, experiment) -> (t, y, u) the experiments run in f instead of [plant]."""
        options = _tune_options(method, seed, policy, plant, on_cycle,
                                None if plant is not None else self._probe)
        return TuneResult(_core.tune(self._case, options))

    def __repr__(self):
        return repr(self._case)


def tune(plant, *, spec=None, amplitude=None, experiment=None, controller=None, learning=None,
         target=None, weights=None, morphing=None, name=None, description=None, method=None,
         seed=None, policy=None, on_cycle=None):
    """Tunes the PID of a plant online (uslc's Algorithm 1, or a baseline by `method`).

    plant: a transfer function string, (num, den), a dict (the case's [plant] table, e.g. with
      uncertainty or a nonlinear plant), or a callable f(gains, experiment) -> (t, y, u) that
      runs one experiment in your own simulator or driver (gains: uslc.Gains; experiment: a dict
      of the settings of docs/PROTOCOL.md) and may return (t, y, u, diverged).
    spec, amplitude: a transfer function alone needs nothing else: without experiment,
      controller, target and weights the case is derived from an open-loop probe of the plant
      as `uslc tune --plant TF --spec SPEC --amplitude R` derives it (spec "robust", "balanced",
      the default, or "fast"; amplitude 1); see case_for_plant.
    experiment, controller, learning, target, weights, morphing: the case file's tables as dicts
      (docs/CASES.md), with the same keys, defaults, checks and messages.
    method, seed, policy: as `uslc tune --method --seed --policy`.
    on_cycle: called with each experiment's record (a dict, as in `history`) as it ends.
    An exception raised by plant or on_cycle ends the tune and is raised again; Ctrl-C stops it
    between experiments (KeyboardInterrupt).
    """
    plant_function = plant if callable(plant) else None
    tables = {"name": name, "description": description, "controller": controller,
              "experiment": experiment, "target": target, "weights": weights,
              "learning": learning, "morphing": morphing}
    derived = plant_function is None and not isinstance(plant, dict) and all(
        tables[k] is None for k in ("controller", "experiment", "target", "weights"))
    options = _tune_options(method, seed, policy, plant_function, on_cycle)
    if derived:
        if any(v is not None for v in tables.values()):
            raise ValueError("uslc.tune: a case derived from the plant (no experiment, controller, "
                             "target or weights given) takes no other table: " +
                             ", ".join(k for k, v in tables.items() if v is not None))
        derived_case = case_for_plant(plant, spec, amplitude)
        options.probe = derived_case._probe
        return TuneResult(_core.tune(derived_case._case, options))
    if spec is not None or amplitude is not None:
        raise ValueError("uslc.tune: spec and amplitude derive the case from a transfer function "
                         "alone; with experiment, controller, target or weights tables give the "
                         "amplitude in experiment= and the targets in target=")
    if plant_function is None:
        tables["plant"] = dict(plant) if isinstance(plant, dict) else {
            "transfer_function": _plant_text(plant)}
    core_case = _core.case_from_tables(tables, plant_function is None)
    return TuneResult(_core.tune(core_case, options))


def case_for_plant(plant, spec=None, amplitude=None):
    """The case `uslc tune --plant TF --spec SPEC --amplitude R` derives for a transfer function
    (a string or (num, den)): an open-loop probe finds its gain and time scale, the batch's rule
    sets the window, the initial gains and the targets, the spec the overshoot target and the Ms
    limit (docs/CASES.md, "A plant without a case file"). Its TOML, as `--print-case` prints
    it, is in .toml. Raises ValueError for a bad plant, spec or amplitude, uslc.Error for a plant
    the probe refuses (open-loop unstable, never moving)."""
    core_case, text, probe = _core.case_for_transfer_function(
        _plant_text(plant), "balanced" if spec is None else spec, 1.0 if amplitude is None else amplitude)
    case = Case(core_case, probe)
    case.toml = text
    return case


class Policy:
    """The policy network: Policy() is the shipped model (found as the CLI finds it), Policy(path)
    another model file."""

    def __init__(self, path=None):
        self._policy = _core.Policy(None if path is None else os.fspath(path))

    def predict(self, features, limited=True):
        """The gain update (d1, d2, d3) for 17 features (uslc.feature_names order), or an (m, 17)
        array -> (m, 3); with the limiting protection unless limited=False. Returns
        (update, status): status "ok", "limited" or "invalid_input" (a list for a batch)."""
        return self._policy.predict(features, limited)

    label_space = property(lambda self: self._policy.label_space)
    feature_names = property(lambda self: self._policy.feature_names)
    output_names = property(lambda self: self._policy.output_names)
    layer_sizes = property(lambda self: self._policy.layer_sizes)


def shipped_policy_path():
    """Where the shipped policy models/uslc-policy.json was found."""
    return _core.shipped_policy_path()
