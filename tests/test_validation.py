"""The shared parameter check: one set of rules, booleans never pass as numbers."""

import numbers

import numpy as np
import pytest

from sklmotion._validation import (
    Bool,
    InstanceOf,
    Interval,
    InvalidParameterError,
    Options,
    check_params,
)
from sklmotion.densify import DTWDensifier
from sklmotion.parts import BodyPartPCA
from sklmotion.reconstruct.correction import PartCorrector
from sklmotion.reconstruct.reconstructor import MeshReconstructor
from sklmotion.regression import AffineMappingRegressor, MotionTransferRegressor
from sklmotion.rigid import RigidDisplacementEncoder
from sklmotion.transfer import MotionTransfer

ESTIMATORS = [DTWDensifier, BodyPartPCA, PartCorrector, MeshReconstructor,
              AffineMappingRegressor, MotionTransferRegressor, RigidDisplacementEncoder,
              MotionTransfer]


def _integer_params(cls):
    return [(cls, name) for name, rules in cls._param_rules.items()
            if any(isinstance(r, Interval) and r.kind is numbers.Integral for r in rules)]


def _real_params(cls):
    return [(cls, name) for name, rules in cls._param_rules.items()
            if any(isinstance(r, Interval) and r.kind is numbers.Real for r in rules)]


@pytest.mark.parametrize("cls", ESTIMATORS, ids=lambda c: c.__name__)
def test_rules_name_real_parameters_and_defaults_pass(cls):
    est = cls()
    assert set(cls._param_rules) <= set(est.get_params())
    check_params(est)


@pytest.mark.parametrize(("cls", "name"), [p for c in ESTIMATORS for p in _integer_params(c)],
                         ids=lambda v: getattr(v, "__name__", v))
@pytest.mark.parametrize("value", [True, False, np.True_, 2.0, "3"])
def test_booleans_floats_and_strings_rejected_for_integer_params(cls, name, value):
    est = cls().set_params(**{name: value})
    with pytest.raises(InvalidParameterError, match=f"{cls.__name__}: {name} must be"):
        check_params(est)


@pytest.mark.parametrize(("cls", "name"), [p for c in ESTIMATORS for p in _real_params(c)],
                         ids=lambda v: getattr(v, "__name__", v))
@pytest.mark.parametrize("value", [True, np.nan, "0.1"])
def test_booleans_nan_and_strings_rejected_for_real_params(cls, name, value):
    est = cls().set_params(**{name: value})
    with pytest.raises(InvalidParameterError, match=f"{name} must be"):
        check_params(est)


def test_fit_runs_the_check_first():
    X = np.zeros((4, 9))
    with pytest.raises(InvalidParameterError, match="n_neighbors must be an int >= 1; got True"):
        MeshReconstructor(n_neighbors=True).fit(X, np.zeros((1, 3), int), None)
    with pytest.raises(InvalidParameterError, match="max_run must be None or an int >= 1"):
        DTWDensifier(max_run=True).fit([(X, X, [(0, 0)])])
    with pytest.raises(InvalidParameterError, match="n_restarts_optimizer must be an int >= 0"):
        MotionTransferRegressor(n_restarts_optimizer=True).fit(X, X)
    with pytest.raises(InvalidParameterError, match="regularization must be a float > 0"):
        AffineMappingRegressor(regularization=False).fit(X, X)
    with pytest.raises(InvalidParameterError,
                       match="child_placement must be a bool or one of 'joint'; got 1"):
        BodyPartPCA(child_placement=1).fit(X)
    # the error is both a ValueError and a TypeError, like scikit-learn's
    assert issubclass(InvalidParameterError, ValueError)
    assert issubclass(InvalidParameterError, TypeError)


def test_rule_descriptions_and_bounds():
    assert str(Interval(numbers.Integral, 1)) == "an int >= 1"
    assert str(Interval(numbers.Real, 0, 1, closed="left")) == "a float in [0, 1)"
    assert str(Interval(numbers.Real, 0, None, closed="neither")) == "a float > 0"
    assert str(Options("a", "b")) == "one of 'a', 'b'"
    unit = Interval(numbers.Real, 0, 1, closed="left")
    assert unit.accepts(0) and unit.accepts(0.5) and unit.accepts(np.float32(0.9))
    assert not unit.accepts(1.0) and not unit.accepts(-1e-9) and not unit.accepts(False)
    assert Interval(numbers.Integral, 1).accepts(np.int64(3))
    assert not Options(1).accepts(True) and Options("x").accepts(np.str_("x"))
    assert Bool().accepts(np.bool_(True)) and not Bool().accepts(1)
    assert InstanceOf(dict, "a dict").accepts({}) and not InstanceOf(dict, "a dict").accepts([])

    class Est:
        _param_rules = {"k": [None, Interval(numbers.Integral, 1), Options("auto")]}
        k = 0

    with pytest.raises(InvalidParameterError,
                       match=r"Est: k must be None, an int >= 1 or one of 'auto'; got 0"):
        check_params(Est())
