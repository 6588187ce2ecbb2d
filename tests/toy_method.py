"""A reader's own method, in a module of its own: a constant action every slot (users keep the default
split and join UAV 0, UAVs hover), stored in the record as its two actions. Importing this module
registers the method ``"toy-constant"`` and its policy kind (:mod:`mcs.experiments.methods`): the one
edit such a method needs to train, be evaluated and stored, and appear in the tables and figures."""

from mcs.envs.evaluate import ConstantPolicy
from mcs.experiments.methods import Method, PolicyKind, Trained, register_method, register_policy_kind

USER_ACTION, UAV_ACTION = 0.25, -0.5


def make_constant(context) -> Trained:
    policy = ConstantPolicy(USER_ACTION, UAV_ACTION)
    return Trained(policy)


def _store(policy, out_dir, name) -> dict:
    return {"user_action": float(policy.user_action), "uav_action": float(policy.uav_action)}


def _load(entry, cfg, out_dir, load_source):
    return ConstantPolicy(entry["user_action"], entry["uav_action"])


KIND = register_policy_kind(PolicyKind("toy-constant", ConstantPolicy, _store, load=_load))
METHOD = register_method(
    Method("toy-constant", "toy constant", dict(color="C9", marker="*"), train=make_constant, order=10)
)
