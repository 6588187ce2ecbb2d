"""mcs: the system model of UAV-assisted mobile crowdsensing, CKAN-HAPPO and the book's experiments.

The names most readers need are importable from here; every one lives in a small submodule that
the book explains (``mcs.channel``, ``mcs.energy``, ``mcs.theorem1``, ``mcs.vector_env``, ...).
``mcs.train_happo`` and ``mcs.evaluate_policy`` are the functions ``mcs.train.train`` and
``mcs.evaluate.evaluate``, under names that leave the modules ``mcs.train`` and ``mcs.evaluate`` as
they are.
"""

from mcs.centralized_env import CentralizedEnv
from mcs.config import ScenarioConfig
from mcs.energy import flight_power
from mcs.evaluate import evaluate as evaluate_policy
from mcs.happo import HAPPOConfig
from mcs.heuristic import heuristic_policy
from mcs.pettingzoo_env import UAVMCSEnv
from mcs.policy import load_policy
from mcs.theorem1 import optimal_local_cpu
from mcs.train import train as train_happo
from mcs.vector_env import VectorUAVMCS

__all__ = [
    "CentralizedEnv",
    "HAPPOConfig",
    "ScenarioConfig",
    "UAVMCSEnv",
    "VectorUAVMCS",
    "evaluate_policy",
    "flight_power",
    "heuristic_policy",
    "load_policy",
    "optimal_local_cpu",
    "train_happo",
]
