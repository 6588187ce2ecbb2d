"""mcs.core.validation: fields declare their rule once; a bad value names the class, the field, what is
allowed and the value; a bool is never an int or a number."""

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import pytest

from mcs.agents.happo import HAPPOConfig
from mcs.agents.networks import ActorConfig
from mcs.core import validation
from mcs.core.validation import (
    checked,
    choice,
    flag,
    number_rule,
    optional,
    positive,
    positive_int,
    probability,
    validate,
)
from mcs.model.config import ScenarioConfig


@dataclass(frozen=True)
class Toy:
    count: int = positive_int(2)
    rate: float = probability(0.5)
    scale: float = positive(1.0)
    beta: float = checked(number_rule(0.0, 1.0, low_open=True), 1.0)
    on: bool = flag(True)
    kind: str = choice("a", ("a", "b"))
    length: int | None = checked(optional(validation.POSITIVE_INT), None)
    free: str = "anything"  # no rule: not checked

    def __post_init__(self):
        validate(self)


@pytest.mark.parametrize(
    "name, bad, message",
    [
        ("count", True, "Toy.count must be a positive int, got True"),
        ("count", 0, "Toy.count must be a positive int, got 0"),
        ("count", 2.0, "Toy.count must be a positive int, got 2.0"),
        ("rate", True, "Toy.rate must be a number in [0, 1], got True"),
        ("rate", 1.5, "Toy.rate must be a number in [0, 1], got 1.5"),
        ("rate", math.nan, "Toy.rate must be a number in [0, 1], got nan"),
        ("scale", False, "Toy.scale must be a finite number > 0, got False"),
        ("scale", 0.0, "Toy.scale must be a finite number > 0, got 0.0"),
        ("scale", math.inf, "Toy.scale must be a finite number > 0, got inf"),
        ("scale", "1", "Toy.scale must be a finite number > 0, got '1'"),
        ("beta", 0.0, "Toy.beta must be a number in (0, 1], got 0.0"),
        ("on", 1, "Toy.on must be a bool, got 1"),
        ("on", np.bool_(True), "Toy.on must be a bool, got "),
        ("kind", "c", "Toy.kind must be one of ('a', 'b'), got 'c'"),
        ("length", 0, "Toy.length must be None or a positive int, got 0"),
    ],
)
def test_a_bad_value_names_the_class_the_field_what_is_allowed_and_the_value(name, bad, message):
    with pytest.raises(ValueError) as excinfo:
        Toy(**{name: bad})
    assert str(excinfo.value).startswith(message)


def test_good_values_and_the_bounds_themselves_pass():
    toy = Toy(count=1, rate=0.0, scale=1e-300, beta=1.0, on=False, kind="b", length=3, free=None)
    assert (toy.count, toy.rate, toy.beta, toy.length) == (1, 0.0, 1.0, 3)
    Toy(rate=1, scale=np.float64(2.0))  # ints are numbers, numpy floats too


def test_rules_lists_the_declared_fields_and_equal_rules_compare_equal():
    assert list(validation.rules(Toy)) == ["count", "rate", "scale", "beta", "on", "kind", "length"]
    assert validation.rules(Toy)["rate"] == validation.PROBABILITY == number_rule(0.0, 1.0)
    assert number_rule(0.0, 1.0, low_open=True) != validation.PROBABILITY


@pytest.mark.parametrize("cls", [ScenarioConfig, HAPPOConfig, ActorConfig])
def test_every_field_of_the_configurations_declares_its_rule(cls):
    assert set(validation.rules(cls)) == {f.name for f in dataclasses.fields(cls)}


@pytest.mark.parametrize(
    "cls, name",
    [
        (HAPPOConfig, "num_envs"),
        (HAPPOConfig, "ppo_epochs"),
        (ActorConfig, "kan_grid_size"),
        (ScenarioConfig, "num_slots"),
    ],
)
def test_a_bool_is_never_a_count(cls, name):
    with pytest.raises(ValueError, match=rf"^{cls.__name__}\.{name} must be a positive int, got True$"):
        cls(**{name: True})


@pytest.mark.parametrize(
    "cls, name",
    [
        (HAPPOConfig, "clip_eps"),
        (HAPPOConfig, "gamma"),
        (ActorConfig, "std_scale"),
        (ActorConfig, "std_init_logit"),
        (ScenarioConfig, "kappa"),
    ],
)
def test_a_bool_is_never_a_number(cls, name):
    with pytest.raises(ValueError, match=rf"^{cls.__name__}\.{name} must be .*, got True$"):
        cls(**{name: True})


def test_the_configurations_messages():
    with pytest.raises(
        ValueError, match=r"^HAPPOConfig\.value_norm_beta must be a number in \(0, 1\], got 1\.5$"
    ):
        HAPPOConfig(value_norm_beta=1.5)
    with pytest.raises(
        ValueError, match=r"^HAPPOConfig\.critic_hidden must be a tuple of positive ints, got \(32, True\)$"
    ):
        HAPPOConfig(critic_hidden=(32, True))
    with pytest.raises(ValueError, match=r"^ActorConfig\.cnn_kernel_size must be a positive odd int, got 4$"):
        ActorConfig(cnn_kernel_size=4)
    with pytest.raises(
        ValueError, match=r"^ActorConfig\.cnn_channels must be a non-empty tuple of positive ints, got \(\)$"
    ):
        ActorConfig(cnn_channels=())
    with pytest.raises(
        ValueError,
        match=r"^ScenarioConfig\.sensing_rate_bps must be a \(low, high\) tuple .*low <= high, "
        r"got \(2\.0, 1\.0\)$",
    ):
        ScenarioConfig(sensing_rate_bps=(2.0, 1.0))


def test_lists_from_json_become_tuples_where_the_configuration_says_so():
    assert HAPPOConfig(critic_hidden=[16, 16], share_actor_types=["uav"]).critic_hidden == (16, 16)
    assert ActorConfig(mlp_hidden=[8]).mlp_hidden == (8,)
    with pytest.raises(ValueError, match="ScenarioConfig.sensing_rate_bps"):
        ScenarioConfig(
            sensing_rate_bps=[1.0, 2.0]
        )  # ScenarioConfig.from_dict converts, the constructor does not


def test_check_names_what_it_is_given():
    validation.check("MLP in_features", 3, validation.POSITIVE_INT)
    with pytest.raises(ValueError, match=r"^MLP in_features must be a positive int, got False$"):
        validation.check("MLP in_features", False, validation.POSITIVE_INT)
