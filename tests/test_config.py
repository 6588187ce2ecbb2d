"""ScenarioConfig: the defaults are the book's scenario, variants are valid, bad values name the field."""

import dataclasses
import math

import numpy as np
import pytest

from mcs.core import validation
from mcs.model.config import ScenarioConfig, db_to_linear, dbm_to_watt

# the default scenario, value by value: the paper's values, and the book's
# (book: Modelling decisions, 'Constants taken from a source' and 'Chosen constants of the default scenario')
SCENARIO_DEFAULTS = {
    "num_users": 20,
    "num_uavs": 5,
    "area_x_m": 1000.0,
    "area_y_m": 1000.0,
    "num_slots": 20,
    "slot_s": 1.0,
    "sensing_rate_bps": (5e6, 10e6),
    "user_cycles_per_bit": (100.0, 500.0),
    "uav_cycles_per_bit": (100.0, 500.0),
    "user_cpu_hz": 1e9,
    "uav_cpu_hz": 8e9,
    "bandwidth_hz": 10e6,
    "altitude_min_m": 100.0,
    "altitude_max_m": 300.0,
    "max_speed_mps": 30.0,
    "max_accel_mps2": 3.0,
    "blade_profile_power_w": 79.86,
    "induced_power_w": 88.63,
    "rotor_solidity": 0.05,
    "hover_induced_velocity_mps": 3.6,
    "tip_speed_mps": 120.0,
    "fuselage_drag_ratio": 0.6,
    "air_density_kg_m3": 1.225,
    "rotor_disc_area_m2": 0.503,
    "climb_weight_n": 20.0,
    "gain_at_1m_db": -30.0,
    "noise_dbm_per_hz": -127.0,
    "rician_k_db": 10.0,
    "tx_power_w": 0.2,
    "kappa": 1e-28,
    "sensing_energy_j_per_bit": 1e-8,
    "user_energy_budget_j": (0.05, 0.25),
    "uav_energy_budget_j": (250.0, 350.0),
    "min_separation_m": 50.0,
    "gm_speed_memory": 0.5,
    "gm_direction_memory": 0.5,
    "gm_mean_speed_mps": 2.0,
    "gm_speed_noise_mps": 1.0,
    "gm_direction_noise_rad": 0.5,
    # penalty factors and the default user reward (book: Modelling decisions, 'Penalty factors')
    "user_reward": "objective",
    "penalty_user_energy": 200.0,
    "penalty_user_data": 2.0,
    "penalty_user_compute": 1.0,
    "penalty_uav_energy": 50.0,
    "penalty_uav_compute": 1.0,
    "penalty_area": 1.0,
    "penalty_separation": 1.0,
    "energy_tolerance_j": 1e-9,
}


@pytest.mark.parametrize("name", sorted(SCENARIO_DEFAULTS))
def test_default_equals_spec(name):
    assert getattr(ScenarioConfig(), name) == SCENARIO_DEFAULTS[name]


def test_derived_quantities():
    cfg = ScenarioConfig()
    assert cfg.horizon_s == 20.0  # T = N delta
    assert cfg.gain_at_1m == pytest.approx(1e-3, rel=1e-12)  # -30 dB
    assert cfg.noise_w_per_hz == pytest.approx(10 ** (-15.7), rel=1e-12)  # -127 dBm/Hz = -157 dBW/Hz
    assert cfg.rician_k == pytest.approx(10.0, rel=1e-12)  # 10 dB
    assert cfg.hover_power_w == pytest.approx(168.49, abs=1e-12)  # P0 + P_i
    assert db_to_linear(3.0) == pytest.approx(1.9952623, rel=1e-7)
    assert dbm_to_watt(30.0) == 1.0


def test_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        ScenarioConfig().num_users = 3


@pytest.mark.parametrize(
    "changes",
    [
        {"num_uavs": 3},
        {"num_users": 1, "num_uavs": 1},
        {"uav_cpu_hz": 4e9},
        {"altitude_min_m": 200.0, "altitude_max_m": 200.0},  # z_min == z_max is allowed
        {"user_energy_budget_j": (0.1, 0.1)},
        {"gm_speed_memory": 0.0, "gm_direction_memory": 1.0},
        {"gain_at_1m_db": -40.0, "noise_dbm_per_hz": -174.0, "rician_k_db": -3.0},
        {"user_reward": "paper", "user_relative_features": True, "uav_sees_association": True},
        {"slot_s": np.float64(0.5)},  # numpy reals are reals
        {"area_x_m": 500},  # an int where a float is expected is fine
    ],
)
def test_valid_variants(changes):
    cfg = dataclasses.replace(ScenarioConfig(), **changes)
    for name, value in changes.items():
        assert getattr(cfg, name) == value
    assert cfg.replace(**changes) == cfg
    assert ScenarioConfig.from_dict(cfg.to_dict()) == cfg


def test_to_dict_round_trip_and_unknown_key():
    cfg = ScenarioConfig(num_uavs=3)
    data = cfg.to_dict()
    assert data["sensing_rate_bps"] == [5e6, 10e6]  # JSON-ready lists
    assert ScenarioConfig.from_dict(data) == cfg
    with pytest.raises(ValueError, match="no_such_field"):
        ScenarioConfig.from_dict({**data, "no_such_field": 1})


def _fields(*rules):
    """The ScenarioConfig fields that declare one of ``rules``."""
    return [name for name, rule in validation.rules(ScenarioConfig).items() if rule in rules]


POSITIVE = _fields(validation.POSITIVE)
NON_NEGATIVE = _fields(validation.NON_NEGATIVE)
UNIT_INTERVAL = _fields(validation.PROBABILITY)
COUNTS = _fields(validation.POSITIVE_INT)
RANGES = _fields(validation.LOW_HIGH)
FLAGS = _fields(validation.FLAG)


def test_every_field_declares_its_rule():
    assert set(validation.rules(ScenarioConfig)) == {f.name for f in dataclasses.fields(ScenarioConfig)}


@pytest.mark.parametrize(
    "name", _fields(validation.POSITIVE, validation.NON_NEGATIVE, validation.PROBABILITY, validation.FINITE)
)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, "1.0", None, True])
def test_non_finite_or_wrong_type_real_raises(name, bad):
    with pytest.raises(ValueError, match=name):
        ScenarioConfig(**{name: bad})


@pytest.mark.parametrize("name", POSITIVE)
@pytest.mark.parametrize("bad", [0.0, -1.0])
def test_positive_fields_reject_zero_and_negative(name, bad):
    with pytest.raises(ValueError, match=name) as excinfo:
        ScenarioConfig(**{name: bad})
    assert repr(bad) in str(excinfo.value)


@pytest.mark.parametrize("name", NON_NEGATIVE)
def test_non_negative_fields(name):
    assert getattr(ScenarioConfig(**{name: 0.0}), name) == 0.0
    with pytest.raises(ValueError, match=name):
        ScenarioConfig(**{name: -1e-3})


@pytest.mark.parametrize("name", UNIT_INTERVAL)
@pytest.mark.parametrize("bad", [-0.1, 1.5])
def test_unit_interval_fields(name, bad):
    with pytest.raises(ValueError, match=name):
        ScenarioConfig(**{name: bad})


@pytest.mark.parametrize("name", COUNTS)
@pytest.mark.parametrize("bad", [0, -3, 2.0, 2.5, True, False, "4", None, math.nan])
def test_counts_must_be_positive_int(name, bad):
    with pytest.raises(ValueError, match=name) as excinfo:
        ScenarioConfig(**{name: bad})
    assert repr(bad) in str(excinfo.value)


@pytest.mark.parametrize("name", RANGES)
@pytest.mark.parametrize(
    "bad",
    [
        (2.0, 1.0),
        (-1.0, 1.0),
        (0.0, 1.0),
        (1.0, math.nan),
        (1.0,),
        (1.0, 2.0, 3.0),
        [1.0, 2.0],
        1.0,
        ("1", 2.0),
        (True, 2.0),
    ],
)
def test_ranges(name, bad):
    with pytest.raises(ValueError, match=name):
        ScenarioConfig(**{name: bad})


@pytest.mark.parametrize("name", FLAGS)
@pytest.mark.parametrize("bad", [1, 0, "yes", None, np.float64(1.0)])
def test_flags_must_be_bool(name, bad):
    with pytest.raises(ValueError, match=name):
        ScenarioConfig(**{name: bad})


def test_altitude_order():
    with pytest.raises(ValueError, match="altitude_min_m.*301.0.*300.0"):
        ScenarioConfig(altitude_min_m=301.0)
    with pytest.raises(ValueError, match="altitude_min_m"):
        dataclasses.replace(ScenarioConfig(), altitude_max_m=50.0)


@pytest.mark.parametrize("bad", ["Paper", "", None, 1])
def test_user_reward_choice(bad):
    with pytest.raises(ValueError, match="user_reward"):
        ScenarioConfig(user_reward=bad)


def test_replace_validates():
    with pytest.raises(ValueError, match="num_uavs"):
        ScenarioConfig().replace(num_uavs=0)
    with pytest.raises(ValueError, match="tx_power_w"):
        dataclasses.replace(ScenarioConfig(), tx_power_w=-0.2)


def test_from_dict_names_the_class_and_the_unknown_fields():
    from mcs.agents.happo import HAPPOConfig
    from mcs.agents.networks import ActorConfig

    for cls in (ScenarioConfig, HAPPOConfig, ActorConfig):
        with pytest.raises(ValueError, match=rf"{cls.__name__} has no field\(s\) \['bogus'\]"):
            cls.from_dict({"bogus": 1})
        with pytest.raises(ValueError, match=rf"{cls.__name__}.from_dict needs a dict"):
            cls.from_dict([("bogus", 1)])
        assert cls.from_dict(cls().to_dict()) == cls()


def test_implausible_values_warn_and_list_everything_that_looks_wrong():
    import warnings

    from mcs.model.config import ImplausibleScenarioWarning

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ScenarioConfig()  # the paper's scenario: no warning
        ScenarioConfig(num_users=3, num_uavs=2, area_x_m=200.0, area_y_m=200.0)
    with pytest.warns(ImplausibleScenarioWarning) as caught:
        cfg = ScenarioConfig(bandwidth_hz=5.0, min_separation_m=5000.0)
    assert cfg.bandwidth_hz == 5.0  # built all the same
    (message,) = [str(w.message) for w in caught]
    assert (
        "bandwidth_hz = 5 is below 1 kHz" in message
        and "min_separation_m = 5000 exceeds the area's diagonal 1414 m" in message
    )
