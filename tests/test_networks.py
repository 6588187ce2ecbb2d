"""Actors, critics and BatchedActors (mcs/agents/networks/; book: Modelling decisions, 'The networks')."""

import math

import pytest
import torch
from torch import nn

from mcs.agents.happo import HAPPOConfig
from mcs.agents.networks import (
    ACTOR_KINDS,
    MLP,
    ActorConfig,
    BatchedActors,
    CNNTrunk,
    KANHead,
    kan_head_num_parameters,
    kan_matched_hidden,
    make_actor,
    register_actor_kind,
)
from mcs.agents.policy import load_policy
from mcs.agents.train import train as train_happo
from mcs.envs.evaluate import evaluate
from mcs.model.config import ScenarioConfig

USER = (20, 7)  # paper scenario: user obs 5 + 3U, action 2 + U (U = 5)
UAV = (76, 43)  # UAV obs 3U + 1 + 3K, action 3 + 2K (K = 20)
TRUNK = 8 * (1 * 3 + 1) + 16 * (8 * 3 + 1)  # two Conv1d layers, kernel 3: 432
INITIAL_STD = 0.5 / (1.0 + math.exp(-1.0))  # 0.5 sigmoid(1) = 0.36553


def mlp_count(sizes):
    return sum(a * b + b for a, b in zip(sizes[:-1], sizes[1:], strict=True))


def hand_counts(obs, act):
    """Hand-computed parameter counts (trunk, head) of each actor kind; std adds act."""
    f = 16 * obs  # trunk features
    kan_head = (f * 16 + 16) + 2 * 16 + 16 * act * (5 + 3 + 1)  # bottleneck + LayerNorm + KAN
    h = round((kan_head - act) / (f + 1 + act))
    return {
        "mlp": (0, mlp_count([obs, 64, 64, act])),
        "cnn": (TRUNK, mlp_count([f, 64, 64, act])),
        "ckan": (TRUNK, kan_head),
        "cnn-kanmatched": (TRUNK, mlp_count([f, h, act])),
    }


def perturbed(actor, scale=0.1):
    """Move every parameter away from its (near-zero) init so actors differ clearly."""
    with torch.no_grad():
        for p in actor.parameters():
            p.add_(scale * torch.randn_like(p))
    return actor


@pytest.mark.parametrize("shape", [USER, UAV], ids=["user", "uav"])
def test_parameter_counts_by_hand(shape):
    obs, act = shape
    for kind, (trunk, head) in hand_counts(obs, act).items():
        actor = make_actor(kind, obs, act)
        assert actor.num_parameters("trunk") == trunk, kind
        assert actor.num_parameters("head") == head, kind
        assert actor.num_parameters("std") == act
        assert actor.num_parameters() == trunk + head + act
        assert actor.parameter_counts() == {
            "trunk": trunk,
            "head": head,
            "std": act,
            "all": trunk + head + act,
        }


def test_parameter_counts_values():
    # the numbers the book prints (user 20 -> 7, UAV 76 -> 43), totals including the std vector
    totals = {kind: make_actor(kind, *USER).num_parameters() for kind in ACTOR_KINDS}
    assert totals == {"mlp": 5966, "cnn": 25598, "ckan": 6615, "cnn-kanmatched": 6678}
    totals = {kind: make_actor(kind, *UAV).num_parameters() for kind in ACTOR_KINDS}
    assert totals == {"mlp": 11926, "cnn": 85318, "ckan": 26171, "cnn-kanmatched": 25718}


@pytest.mark.parametrize("obs,act", [USER, UAV, (35, 7), (96, 43), (1, 1), (3, 100), (200, 2)])
def test_kanmatched_within_5_percent(obs, act):
    kan = make_actor("ckan", obs, act).num_parameters("head")
    matched = make_actor("cnn-kanmatched", obs, act).num_parameters("head")
    assert abs(matched - kan) / kan <= 0.05
    assert kan == kan_head_num_parameters(16 * obs, act)
    assert kan_matched_hidden(320, 7, 6176) == 19  # (6176 - 7) / 328 = 18.8


def test_initial_std_and_mean():
    torch.manual_seed(0)
    obs = torch.rand(256, USER[0])
    for kind in ACTOR_KINDS:
        actor = make_actor(kind, *USER)
        std = actor.std()
        assert std.shape == (7,)
        assert torch.allclose(std, torch.full((7,), INITIAL_STD), atol=1e-7)
        assert abs(INITIAL_STD - 0.3655) < 1e-4 and abs(ActorConfig().initial_std - INITIAL_STD) < 1e-12
        assert torch.allclose(actor.log_std(), std.log(), atol=1e-6)
        with torch.no_grad():
            mean = actor(obs)
        assert mean.shape == (256, 7)
        # last layer near zero: the first policy is about its mean 0 (well inside the std)
        assert mean.abs().max().item() < 0.05, kind


def test_log_prob_entropy_by_hand():
    torch.manual_seed(1)
    actor = perturbed(make_actor("ckan", *USER))
    obs = torch.rand(9, 20)
    actions = torch.randn(9, 7)
    with torch.no_grad():
        mean, std = actor(obs), actor.std()
        expected = (-0.5 * ((actions - mean) / std) ** 2 - std.log() - 0.5 * math.log(2 * math.pi)).sum(-1)
        entropy = (0.5 + 0.5 * math.log(2 * math.pi) + std.log()).sum()
        assert torch.allclose(actor.log_prob(obs, actions), expected, atol=1e-5)
        log_prob, ent = actor.evaluate_actions(obs, actions)
        assert torch.allclose(log_prob, expected, atol=1e-5)
        assert torch.allclose(ent, entropy.expand(9), atol=1e-6)
        assert torch.allclose(actor.entropy(), entropy, atol=1e-6)
        assert actor.entropy(obs).shape == (9,)
        dist = actor.distribution(obs)
        assert isinstance(dist, torch.distributions.Normal)
        assert torch.equal(dist.mean, mean)


def test_wrong_sizes_raise():
    actor = make_actor("cnn", *USER)
    with pytest.raises(ValueError, match=r"obs last dimension expected 20, got shape \(4, 19\)"):
        actor(torch.zeros(4, 19))
    with pytest.raises(ValueError, match="actions last dimension expected 7"):
        actor.log_prob(torch.zeros(4, 20), torch.zeros(4, 6))
    with pytest.raises(ValueError, match="actor kind"):
        make_actor("transformer", 20, 7)
    with pytest.raises(ValueError, match="obs_dim"):
        make_actor("mlp", 0, 7)
    with pytest.raises(ValueError, match="ActorConfig.kan_basis"):
        ActorConfig(kan_basis="fft")
    with pytest.raises(ValueError, match="ActorConfig.cnn_kernel_size"):
        ActorConfig(cnn_kernel_size=4)
    with pytest.raises(ValueError, match="ActorConfig.std_scale"):
        ActorConfig(std_scale=0.0)
    for field, value in (
        ("kan_bottleneck", True),
        ("cnn_channels", (True,)),
        ("mlp_hidden", (64, True)),
        ("cnn_kernel_size", True),
        ("kan_spline_order", False),
    ):
        with pytest.raises(ValueError, match=f"ActorConfig.{field}"):
            ActorConfig(**{field: value})  # a bool is never a size


def test_leading_dims_and_tanh_mean():
    torch.manual_seed(2)
    actor = perturbed(make_actor("mlp", *USER, ActorConfig(tanh_mean=True)), scale=3.0)
    obs = torch.rand(2, 5, 20) * 10
    with torch.no_grad():
        mean = actor(obs)
    assert mean.shape == (2, 5, 7)
    assert mean.abs().max().item() <= 1.0
    assert torch.equal(mean[1], actor(obs[1]).detach())


def test_ckan_far_outside_obs_finite():
    torch.manual_seed(3)
    actor = make_actor("ckan", *USER)
    obs = torch.rand(4, 20)
    obs[0, 3] = 1e3
    obs[1] = -1e6
    obs[2, ::2] = 1e6
    actions = torch.zeros(4, 7)
    loss = -actor.log_prob(obs, actions).sum()
    loss.backward()
    assert torch.isfinite(loss)
    for name, p in actor.named_parameters():
        assert torch.isfinite(p.grad).all(), name
    # every part gets a gradient: trunk, bottleneck, KAN coefficients, std
    assert actor.trunk.convs[0].weight.grad.abs().sum() > 0
    assert actor.head.kan.spline_coeff.grad.abs().sum() > 0
    assert actor.std_logit.grad.abs().sum() > 0


def test_actor_batch_independent():
    torch.manual_seed(4)
    for kind in ACTOR_KINDS:
        actor = perturbed(make_actor(kind, *UAV))
        obs = torch.rand(32, 76)
        with torch.no_grad():
            together = actor(obs)
            alone = torch.cat([actor(obs[i : i + 1]) for i in range(32)])
        assert torch.allclose(together, alone, rtol=1e-5, atol=1e-6), kind


def test_kan_head_maps_into_grid():
    torch.manual_seed(5)
    head = KANHead(64, 3)
    x = torch.randn(10, 64) * 1e4
    z = torch.tanh(head.norm(head.bottleneck(x)))
    assert (z.abs() < 1).all()


def test_trunk_and_mlp_shapes():
    trunk = CNNTrunk(20)
    assert trunk(torch.zeros(3, 20)).shape == (3, 320) and trunk.out_features == 320
    assert trunk.num_parameters() == TRUNK
    assert CNNTrunk(10, channels=(4,), kernel_size=5).num_parameters() == 4 * (5 + 1)
    mlp = MLP(10, (32, 16), 3, activation="tanh")
    assert mlp(torch.zeros(2, 10)).shape == (2, 3)
    assert mlp.num_parameters() == mlp_count([10, 32, 16, 3])


def test_config_round_trip():
    cfg = ActorConfig(cnn_channels=(4, 8), kan_bottleneck=12, tanh_mean=True)
    data = cfg.to_dict()
    assert data["cnn_channels"] == [4, 8]
    assert ActorConfig.from_dict(data) == cfg
    with pytest.raises(ValueError, match=r"ActorConfig has no field"):
        ActorConfig.from_dict({"width": 3})
    actor = make_actor("ckan", 35, 7, cfg)
    assert actor.num_parameters("trunk") == 4 * 4 + 8 * (4 * 3 + 1)
    assert actor.num_parameters("head") == kan_head_num_parameters(8 * 35, 7, bottleneck=12)


@pytest.mark.parametrize("kind", ACTOR_KINDS)
def test_batched_actors_equal_per_actor(kind):
    torch.manual_seed(6)
    actors = [perturbed(make_actor(kind, *USER)) for _ in range(6)]
    batched = BatchedActors(actors)
    obs = torch.rand(6, 32, 20)
    with torch.no_grad():
        expected = torch.stack([a(obs[i]) for i, a in enumerate(actors)])
        expected_std = torch.stack([a.std() for a in actors])
    assert (batched(obs) - expected).abs().max().item() < 1e-6
    assert torch.allclose(batched.std(), expected_std, atol=1e-7)
    # refresh() picks up changed parameters, and only then
    with torch.no_grad():
        for p in actors[3].parameters():
            p.mul_(0.5)
        changed = actors[3](obs[3])
    assert (batched(obs)[3] - changed).abs().max().item() > 1e-4
    batched.refresh()
    assert (batched(obs)[3] - changed).abs().max().item() < 1e-6


def test_batched_actors_sample_and_log_prob():
    torch.manual_seed(7)
    actors = [perturbed(make_actor("ckan", *UAV)) for _ in range(5)]
    batched = BatchedActors(actors)
    obs = torch.rand(5, 8, 76)
    means, _ = batched.sample(obs, deterministic=True)
    assert torch.equal(means, batched(obs))
    a1, lp1 = batched.sample(obs, generator=torch.Generator().manual_seed(3))
    a2, lp2 = batched.sample(obs, generator=torch.Generator().manual_seed(3))
    assert torch.equal(a1, a2) and torch.equal(lp1, lp2)
    assert a1.shape == (5, 8, 43) and lp1.shape == (5, 8)
    with torch.no_grad():
        expected = torch.stack([a.log_prob(obs[i], a1[i]) for i, a in enumerate(actors)])
    assert torch.allclose(lp1, expected, atol=1e-4)
    assert torch.allclose(batched.log_prob(obs, a1), expected, atol=1e-4)
    # the samples are mean + std * standard normal noise drawn from the generator
    noise = torch.randn(means.shape, generator=torch.Generator().manual_seed(3))
    assert torch.allclose(a1, means + batched.std().unsqueeze(1) * noise, atol=1e-6)


def test_batched_actors_bad_input():
    actors = [make_actor("cnn", *USER) for _ in range(3)]
    batched = BatchedActors(actors)
    with pytest.raises(ValueError, match=r"expected shape \(3, B, 20\), got \(2, 4, 20\)"):
        batched(torch.zeros(2, 4, 20))
    with pytest.raises(ValueError, match="actor 1"):
        BatchedActors([make_actor("cnn", *USER), make_actor("ckan", *USER)])
    with pytest.raises(ValueError, match="actor 1"):
        BatchedActors([make_actor("cnn", *USER), make_actor("cnn", 21, 7)])
    with pytest.raises(ValueError, match="at least one"):
        BatchedActors([])


def test_bench_networks_runs():
    from benchmarks.networks_bench import bench_networks

    torch.set_num_threads(2)
    result = bench_networks(batch=16, steps=1, rounds=1, rollout_agents=2, rollout_batch=4, verbose=False)
    assert torch.get_num_threads() == 2  # restored after its one-thread run
    assert set(result["actors"]) == {"user 20->7", "uav 76->43"}
    assert set(result["params"]["user 20->7"]) == set(ACTOR_KINDS)
    assert result["params"]["uav 76->43"]["ckan"] == 26171
    assert result["ratios"]["user 20->7"]["cnn"] == 1.0
    assert set(result["batched"]) == set(ACTOR_KINDS)
    assert isinstance(result["pass"], bool)


@pytest.fixture
def toy_kind():
    """The toy actor kind registered for one test, and removed after it (the registry is global)."""
    import toy_actor  # registers "toy-linear" on its first import: the one edit such a kind needs

    ACTOR_KINDS.setdefault("toy-linear", toy_actor.linear)
    yield toy_actor
    ACTOR_KINDS.pop("toy-linear")


def test_an_actor_kind_registered_in_its_own_module_trains_saves_loads_and_evaluates(tmp_path, toy_kind):
    cfg = ScenarioConfig(num_users=4, num_uavs=2)
    run = train_happo("mlp-happo", cfg, episodes=8, seed=0, num_envs=4, actor_kind="toy-linear")
    groups = run.policy.actors.values()
    assert all(group.kind == "toy-linear" for group in groups)
    assert all(any(isinstance(m, nn.Linear) for m in group.modules()) for group in groups)
    assert not any(isinstance(m, MLP | CNNTrunk | KANHead) for group in groups for m in group.modules())
    run.policy.save(tmp_path / "policy.pt")
    loaded = load_policy(tmp_path / "policy.pt")
    assert evaluate(loaded, cfg, episodes=2) == evaluate(run.policy, cfg, episodes=2)
    with pytest.raises(ValueError, match="registered already"):
        register_actor_kind("toy-linear")(toy_kind.linear)
    with pytest.raises(ValueError, match=r"HAPPOConfig\.actor_kind must be a registered actor kind"):
        HAPPOConfig(actor_kind="no-such-kind")
    with pytest.raises(ValueError, match="actor kind must be one of"):
        make_actor("no-such-kind", *USER)
