"""The public API of ``estimators``: what ``__all__`` names exists and is documented in numpydoc."""

import dataclasses
import inspect

import pytest

import estimators


def sections(doc: str) -> set[str]:
    """The numpydoc section titles of ``doc`` (a title line followed by a line of dashes)."""
    lines = [line.strip() for line in inspect.cleandoc(doc).splitlines()]
    return {title for title, rule in zip(lines, lines[1:]) if rule and set(rule) == {"-"} and len(rule) >= len(title)}


def own_parameters(obj) -> list[str]:
    target = obj.__init__ if inspect.isclass(obj) else obj
    try:
        signature = inspect.signature(target)
    except (TypeError, ValueError):
        return []
    return [p for p in signature.parameters if p not in ("self", "args", "kwargs")]


def test_all_names_exist_and_are_unique():
    assert len(set(estimators.__all__)) == len(estimators.__all__)
    missing = [name for name in estimators.__all__ if not hasattr(estimators, name)]
    assert not missing


@pytest.mark.parametrize("name", estimators.__all__)
def test_public_name_has_numpydoc(name):
    obj = getattr(estimators, name)
    doc = inspect.getdoc(obj)
    assert doc, f"{name} has no docstring"
    found = sections(doc)
    params = own_parameters(obj)
    if inspect.isclass(obj):
        assert "Attributes" in found, f"{name}: no Attributes section"
        if params and not dataclasses.is_dataclass(obj):  # a dataclass's fields are its attributes
            assert "Parameters" in found, f"{name}: no Parameters section for {params}"
    else:
        assert "Parameters" in found, f"{name}: no Parameters section for {params}"
        assert "Returns" in found, f"{name}: no Returns section"
    undocumented = [p for p in params if p not in doc]
    assert not undocumented, f"{name}: parameters not in its docstring: {undocumented}"


@pytest.mark.parametrize("name", [n for n in estimators.__all__ if inspect.isclass(getattr(estimators, n))])
def test_public_methods_have_docstrings(name):
    cls = getattr(estimators, name)
    bare = [m for m, f in vars(cls).items() if not m.startswith("_") and callable(f) and not inspect.getdoc(f)]
    assert not bare, f"{name}: public methods without a docstring: {bare}"


def test_a_section_is_found_only_under_its_rule():
    assert sections("Summary.\n\nParameters\n----------\nx : int\n") == {"Parameters"}
    assert sections("Summary.\n\nParameters\nx : int\n") == set()


def test_rate_estimates_share_one_name():
    """Every estimator that estimates the wheel rates calls them ``nu_hat_`` and their covariance ``P_nu_``."""
    rate_estimators = [estimators.WheelRateFilter, estimators.RateFilteredRLS, estimators.AxesRatesEKF]
    for cls in rate_estimators:
        assert isinstance(inspect.getattr_static(cls, "nu_hat_"), property), cls
        assert isinstance(inspect.getattr_static(cls, "P_nu_"), property), cls
    for cls in (estimators.RecursiveLeastSquares, estimators.GradientAdaptation,
                estimators.BiasCompensatedLeastSquares, estimators.AugmentedMomentumRLS):
        assert cls.nu_hat_ is None, cls  # they use the rates they are given
