"""mcs: the system model of UAV-assisted mobile crowdsensing, CKAN-HAPPO and the book's experiments.

The names most readers need are importable from here; every one lives in a small submodule that
the book explains (``mcs.model.channel``, ``mcs.model.energy``, ``mcs.model.theorem1``,
``mcs.envs.vector_env``, ...). ``mcs.train_happo`` and ``mcs.evaluate_policy`` are the functions
``mcs.agents.train.train`` and ``mcs.envs.evaluate.evaluate``, under names that leave the modules
``mcs.agents.train`` and ``mcs.envs.evaluate`` as they are.
"""

from mcs.agents.happo import HAPPOConfig
from mcs.agents.policy import load_policy
from mcs.agents.train import train as train_happo
from mcs.baselines.heuristic import heuristic_policy
from mcs.envs.centralized_env import CentralizedEnv
from mcs.envs.evaluate import evaluate as evaluate_policy
from mcs.envs.pettingzoo_env import UAVMCSEnv
from mcs.envs.vector_env import VectorUAVMCS
from mcs.model.config import ScenarioConfig
from mcs.model.energy import flight_power
from mcs.model.theorem1 import optimal_local_cpu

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
