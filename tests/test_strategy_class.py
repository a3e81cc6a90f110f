"""A strategy class is checked where Python defines it: its kind and its Params class."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from spo_des.strategies import Strategy
from spo_des.strategies.cached import FixedChunk


@dataclass(frozen=True)
class _Params:
    k: int = 1


def test_a_concrete_strategy_without_a_kind_is_refused_where_it_is_defined():
    with pytest.raises(TypeError, match=r"Nameless names no kind"):

        class Nameless(FixedChunk):
            pass


def test_a_strategy_whose_params_is_no_parameter_class_is_refused_where_it_is_defined():
    refused = r"Unparametrised: its Params: dict must be a frozen dataclass"
    with pytest.raises(TypeError, match=refused):

        class Unparametrised(FixedChunk):
            kind = "unparametrised"
            Params = dict


def test_abstract_strategies_and_declared_bases_need_no_kind():
    class Partial(Strategy):  # decide is left out: abstract, a base to build on
        def horizon(self) -> int:
            return 1

    class Base(FixedChunk, base=True):
        Params = _Params

    class Named(Base):
        kind = "named_test"

    assert Named.kind == "named_test" and Partial.__abstractmethods__ == {"decide"}
