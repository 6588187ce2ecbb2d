"""The numbers of the errata and decisions pages, recomputed with ``mcs``.

``book/errata.md`` and ``book/decisions.md`` are plain text, not executed. How the pages and this
file agree:

- Every number either page prints in **bold** is a key of :func:`computed_numbers`, which maps the
  exact bold text (for example ``"168.49 W"``) to the value(s) it stands for, computed here with
  ``mcs``. The printed number must be the computed value rounded to the printed digits. A bold
  number without an entry fails, and so does an entry whose text is on neither page.
- The tables of the decisions page name a default in their second column
  (``ScenarioConfig.min_separation_m``, ``HAPPOConfig.per_type.user.gamma``, ``ActorConfig.kan_grid_size``,
  ``mcs.envs.vector_env.XI_EPS``; a dotted name reads a key of a mapping field); the value column must print
  exactly that default, and every field of ``ScenarioConfig`` that the page describes as a choice or a
  source is in a table.
- The boxes "Measured with an earlier prototype" quote training results of a prototype that is not
  in the repository, so their numbers cannot be recomputed: they stay on the decisions page (none on
  the errata page), contain no bold number, say that the prototype is not in the repository, and
  point at the chapter that measures the same thing with the committed code.
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import math
import re
from pathlib import Path
from unittest import mock

import numpy as np
import pytest
import torch

import mcs.envs.vector_env as vector_env
import mcs.model.slot as slot
from mcs.agents.buffer import compute_gae
from mcs.agents.happo import HAPPOConfig
from mcs.agents.kan import KANLayer
from mcs.agents.networks import ActorConfig, make_actor
from mcs.agents.train import ALGORITHMS, TrainingRun
from mcs.baselines.heuristic import heuristic_policy
from mcs.envs.evaluate import evaluate
from mcs.envs.vector_env import VectorUAVMCS
from mcs.model.channel import large_scale_gain, rician_power_gain, uplink_rate
from mcs.model.computing import local_bits, offloaded_bits, sensed_bits, uav_computed_bits
from mcs.model.config import ScenarioConfig
from mcs.model.energy import (
    flight_power,
    flight_power_high_speed_limit,
    flight_power_paper,
    local_cpu_energy,
    sensing_energy,
    transmit_energy,
)
from mcs.model.theorem1 import local_cpu_bounds, optimal_local_cpu

REPO_ROOT = Path(__file__).resolve().parent.parent
PAGE = REPO_ROOT / "book" / "errata.md"
DECISIONS_PAGE = REPO_ROOT / "book" / "decisions.md"

BOLD = re.compile(r"\*\*(.+?)\*\*")
PRINTED_NUMBER = re.compile(r"-?\d+(?:\.(\d+))?")
TABLE_NUMBER = re.compile(r"-?\d+(?:\.\d+)?(?:e-?\d+)?")
DEFAULT_NAME = re.compile(r"^`(ScenarioConfig|HAPPOConfig|ActorConfig|mcs\.vector_env)\.(\w+(?:\.\w+)*)`$")
PROTOTYPE_NOTE = re.compile(
    r"```\{admonition\} Measured with an earlier prototype\n:class: note\n(.*?)\n```", re.DOTALL
)
PROTOTYPE_OPENING = "While the model was designed, an earlier prototype of this code (not in the repository)"

# The reference user of the page (its section "A reference user").
REF_SENSING_BPS = 8e6
REF_CYCLES = 300.0
REF_BUDGET_J = 0.1
REF_XI1, REF_XI2 = 0.5, 0.5
REF_DISTANCE_M = 200.0
REF_BANDWIDTH_HZ = 2.5e6
THEOREM1_INSTANCES = 1000  # the page: "repeats the search on 1000 random instances"


@functools.lru_cache(maxsize=1)
def page_text() -> str:
    return PAGE.read_text(encoding="utf-8")


@functools.lru_cache(maxsize=1)
def decisions_text() -> str:
    return DECISIONS_PAGE.read_text(encoding="utf-8")


def bold_numbers(text: str) -> set[str]:
    """The bold spans of ``text`` that contain a digit."""
    return {span for span in BOLD.findall(text) if any(ch.isdigit() for ch in span)}


def velocity(vx: float, vy: float = 0.0, vz: float = 0.0) -> np.ndarray:
    return np.array([vx, vy, vz], dtype=np.float64)


def reference_user(
    cfg: ScenarioConfig, bandwidth_hz: float, scheduled: bool = True, budget_j: float = REF_BUDGET_J
) -> dict:
    """One slot of the reference user: data, energies and Theorem 1's bounds."""
    rate = uplink_rate(bandwidth_hz, large_scale_gain(REF_DISTANCE_M, cfg), cfg) if scheduled else 0.0
    d_sensed = sensed_bits(REF_XI1, REF_SENSING_BPS, cfg)
    d_offloaded = offloaded_bits(REF_XI1, REF_XI2, rate, cfg)
    e_sense = sensing_energy(d_sensed, cfg)
    e_tx = transmit_energy(REF_XI1, REF_XI2, cfg) * float(scheduled)
    bounds = local_cpu_bounds(
        d_sensed, d_offloaded, e_sense, e_tx, REF_XI1, REF_CYCLES, budget_j, cfg.user_cpu_hz, cfg
    )
    f_opt = float(bounds["f_opt"])
    return {
        "rate_bps": float(rate),
        "sensed": float(d_sensed),
        "sent": float(d_offloaded),
        "e_sense": float(e_sense),
        "e_tx": float(e_tx),
        "f_data": float(bounds["f_data"]),
        "f_energy": float(bounds["f_energy"]),
        "f_opt": f_opt,
        "active": int(bounds["active"]),
        "local": float(local_bits(f_opt, REF_XI1, REF_CYCLES, cfg)),
        "energy": float(e_sense + e_tx + local_cpu_energy(f_opt, REF_XI1, cfg)),
    }


def gae_numpy(rewards, values, next_values, gamma, lam, paper_sign=False):
    """GAE of one episode ending after its last step; ``paper_sign`` adds V(s_t) as the paper prints."""
    sign = 1.0 if paper_sign else -1.0
    deltas = rewards + gamma * next_values + sign * values
    advantages = np.zeros_like(deltas)
    running = 0.0
    for t in range(len(deltas) - 1, -1, -1):
        running = deltas[t] + gamma * lam * running
        advantages[t] = running
    return advantages


GAE_REWARDS = np.array([1.0, 1.0, 1.0])
GAE_GAMMA, GAE_LAMBDA = 0.9, 0.95
GAE_VALUES = np.array([1.0 + 0.9 + 0.81, 1.0 + 0.9, 1.0])  # the exact values of the page's example
GAE_NEXT_VALUES = np.array([GAE_VALUES[1], GAE_VALUES[2], 0.0])  # the episode ends after slot 2


def gae_package() -> np.ndarray:
    """``mcs.agents.buffer.compute_gae`` on the page's three-slot example (T = 3, E = 1, one head)."""
    shape = (3, 1, 1)
    done = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64).reshape(3, 1)
    advantages, _ = compute_gae(
        torch.tensor(GAE_REWARDS).reshape(shape),
        torch.tensor(GAE_VALUES).reshape(shape),
        torch.tensor(GAE_NEXT_VALUES).reshape(shape),
        done,
        done,
        GAE_GAMMA,
        GAE_LAMBDA,
    )
    return advantages.reshape(3).numpy()


def separation_penalty_paper(distance_m: float, cfg: ScenarioConfig) -> float:
    """The paper's mu F(||q_u - q_u'||, 0, d_min), F(x, a, b) = -|x - clip(x, a, b)|."""
    return -cfg.penalty_separation * abs(distance_m - min(max(distance_m, 0.0), cfg.min_separation_m))


def separation_penalty_book(distance_m: float, cfg: ScenarioConfig) -> float:
    """The book's -mu max(d_min - ||q_u - q_u'||, 0) (as in ``VectorUAVMCS.step``)."""
    return -cfg.penalty_separation * max(cfg.min_separation_m - distance_m, 0.0)


@functools.lru_cache(maxsize=None)
def trained_actors(algo: str, **overrides) -> dict[str, tuple[int, int]]:
    """Group -> (parameters of one actor network, number of networks), built exactly as every committed
    run builds them: ``mcs.agents.train.TrainingRun`` (``HAPPOConfig()`` with its ``actor_overrides``,
    the users' relative features, the sharing of ``share_actor_types``) for the default scenario.
    Nothing is trained."""
    run = TrainingRun(algo, episodes=1, seed=0, num_envs=1, **overrides)
    return {
        name: (group.networks[0].num_parameters(), len(group.networks))
        for name, group in run.trainer.policy.actors.items()
    }


@functools.lru_cache(maxsize=1)
def theorem1_active_bounds() -> dict:
    """Which bound of Theorem 1 decides f_k* in every user-slot of the heuristic's 64 held-out evaluation
    episodes (default scenario, its grid-searched fixed partition, seeds from EVAL_SEED): the inputs of
    every call of Theorem 1 in ``VectorUAVMCS.step`` (``mcs.model.slot.slot_outcome``) are recorded and
    classified with ``local_cpu_bounds``."""
    policy = heuristic_policy(None)
    calls = []

    def recording(**kwargs):
        f_opt = optimal_local_cpu(**kwargs)
        bounds = local_cpu_bounds(
            kwargs["sensed_bits"],
            kwargs["offloaded_bits"],
            kwargs["sensing_energy_j"],
            kwargs["tx_energy_j"],
            kwargs["xi1"],
            kwargs["cycles_per_bit"],
            kwargs["energy_budget_j"],
            kwargs["f_max_hz"],
            kwargs["cfg"],
        )
        np.testing.assert_array_equal(bounds["f_opt"], f_opt)
        calls.append(
            (
                bounds["active"].ravel(),
                (bounds["f_energy"] < 0).ravel(),
                (np.asarray(kwargs["tx_energy_j"]) > 0).ravel(),
            )
        )
        return f_opt

    with mock.patch.object(slot, "optimal_local_cpu", recording):  # the slot stage that calls Theorem 1
        result = evaluate(policy, None, episodes=64)
    active, over_budget, scheduled = (np.concatenate(parts) for parts in zip(*calls, strict=True))
    return {
        "xi": policy.xi,
        "user_slots": active.size,
        "scheduled": float(scheduled.mean()),
        "share": {k: float(np.mean(active == k)) for k in (-1, 0, 1, 2)},
        "over_budget": float(over_budget.mean()),
        "violation_rate_user_energy": float(result["violation_rate_user_energy"]),
    }


@functools.lru_cache(maxsize=1)
def computed_numbers() -> dict[str, tuple[float, ...]]:
    """Bold text of the page -> the value(s) it prints, in the page's units."""
    cfg = ScenarioConfig()
    thermal = cfg.replace(noise_dbm_per_hz=-174.0)
    mbit, ghz = 1e-6, 1e-9

    # E1-E3: flight power
    def exact(*v):
        return float(flight_power(velocity(*v), cfg))

    def printed(*v):
        return float(flight_power_paper(velocity(*v), cfg))

    def limit(*v):
        return float(flight_power_high_speed_limit(velocity(*v), cfg))

    speeds = np.linspace(0.0, cfg.max_speed_mps, 30001)
    grid = np.stack([speeds, np.zeros_like(speeds), np.zeros_like(speeds)], axis=-1)
    exact_curve = flight_power(grid, cfg)
    printed_curve = flight_power_paper(grid[1:], cfg)  # the printed formula is infinite at V = 0
    fast = velocity(cfg.max_speed_mps)
    parasite = float(flight_power(fast, cfg) - flight_power(fast, cfg.replace(fuselage_drag_ratio=0.0)))

    # E4, sourced N0: rates of the reference bandwidth at mean fading
    def rate(distance, scenario=cfg, amplitude=False):
        gain = large_scale_gain(distance, scenario)
        return float(uplink_rate(REF_BANDWIDTH_HZ, np.sqrt(gain) if amplitude else gain, scenario))

    # E5: the largest change of beta0/d^2 over one slot's flight at v_max, lowest altitude
    start = np.linspace(0.0, 1500.0, 150001)
    travel = cfg.max_speed_mps * cfg.slot_s
    before = large_scale_gain(np.hypot(start, cfg.altitude_min_m), cfg)
    after = large_scale_gain(np.hypot(start + travel, cfg.altitude_min_m), cfg)
    gain_change_db = float(np.max(10.0 * np.log10(before / after)))

    # E6, E8, E9: the reference user
    ref = reference_user(cfg, REF_BANDWIDTH_HZ)
    wide = reference_user(cfg, 2 * REF_BANDWIDTH_HZ)
    alone = reference_user(cfg, 0.0, scheduled=False)
    broke = reference_user(cfg, REF_BANDWIDTH_HZ, budget_j=0.05)
    frequencies = np.linspace(0.0, cfg.user_cpu_hz, 1_000_001)
    feasible = (local_bits(frequencies, REF_XI1, REF_CYCLES, cfg) + ref["sent"] <= ref["sensed"]) & (
        ref["e_sense"] + ref["e_tx"] + local_cpu_energy(frequencies, REF_XI1, cfg) <= REF_BUDGET_J
    )
    brute_force = float(frequencies[feasible].max())
    literal_k = float(
        np.cbrt((REF_BUDGET_J - ref["e_sense"] - ref["e_tx"]) / (1.0 * (1 - REF_XI1) * cfg.slot_s))
    )
    ref_computed = float(uav_computed_bits(2e9, REF_XI1, REF_XI2, 250.0, cfg))
    ref_total = ref["local"] + min(ref_computed, ref["sent"])
    wide_computed = float(uav_computed_bits(4e9, REF_XI1, REF_XI2, 200.0, cfg))

    def compute_terms(factor):  # D^comp + P^t with penalty factor mu^t
        return wide_computed - factor * max(wide_computed - wide["sent"], 0.0)

    # E11: GAE
    ours = gae_package()
    paper_gae = gae_numpy(GAE_REWARDS, GAE_VALUES, GAE_NEXT_VALUES, GAE_GAMMA, GAE_LAMBDA, paper_sign=True)

    # E12, E13, E14, E15
    epochs = HAPPOConfig.harl().ppo_epochs
    env = VectorUAVMCS(cfg, num_envs=1, seed=0)
    swapped_users, swapped_uavs = cfg.num_uavs, cfg.num_users  # the Fig. 6 text: 5 users, 20 UAVs
    kan = KANLayer(16, 7).num_parameters()
    linear = sum(p.numel() for p in torch.nn.Linear(16, 7).parameters())
    actors = {
        (kind, who): make_actor(kind, obs, act).num_parameters()
        for kind in ("ckan", "cnn", "mlp", "cnn-kanmatched")
        for who, obs, act in (
            ("user", env.user_obs_dim, env.user_action_dim),
            ("uav", env.uav_obs_dim, env.uav_action_dim),
        )
    }
    trained = {
        (ALGORITHMS[algo], who): trained_actors(algo)[who][0]
        for algo in ("ckan-happo", "cnn-happo", "mlp-happo", "cnnmatched-happo")
        for who in ("user", "uav")
    }
    networks = sum(count for _, count in trained_actors("ckan-happo").values())
    networks_unshared = sum(count for _, count in trained_actors("ckan-happo", share_actor_types=()).values())

    # decisions: which bound of Theorem 1 is active; one band split between the UAVs
    active = theorem1_active_bounds()
    split_band = float(
        uplink_rate(REF_BANDWIDTH_HZ / cfg.num_uavs, large_scale_gain(REF_DISTANCE_M, cfg), cfg)
    )

    # decisions
    fading = rician_power_gain(np.random.default_rng(0), 400_000, cfg)
    best_mbit_per_joule = (
        float(uplink_rate(cfg.bandwidth_hz, large_scale_gain(cfg.altitude_min_m, cfg), cfg))
        / cfg.tx_power_w
        * mbit
    )

    return {
        # reference user
        "0.04 J": (ref["e_sense"],),
        "0.05 J": (ref["e_tx"],),
        # E1
        "168.49 W": (exact(0), exact(0, 0, -10)),
        "166.82 W": (exact(1),),
        "398.95 W": (printed(1),),
        "150.18 W": (exact(cfg.hover_induced_velocity_mps),),
        "105.13 W": (printed(cfg.hover_induced_velocity_mps),),
        "122.41 W": (exact(10), float(exact_curve.min()), exact(10, 0, -10)),
        "93.96 W": (printed(10),),
        "122.67 W": (limit(10),),
        "355.02 W": (exact(30), limit(30)),
        "344.74 W": (printed(30),),
        "10.0 m/s": (float(speeds[np.argmin(exact_curve)]),),
        "90.33 W": (float(printed_curve.min()),),
        "7.2 m/s": (float(speeds[1:][np.argmin(printed_curve)]),),
        # E2
        "-31.51 W": (exact(0) + cfg.climb_weight_n * -10.0,),
        "-106.04 W": (printed(10, 0, -10),),
        # E3
        "249.55 W": (parasite,),
        "70%": (100.0 * parasite / exact(30),),
        # E4
        "8.66 Mbit/s": (rate(200) * mbit,),
        "39.88 Mbit/s": (rate(200, amplitude=True) * mbit,),
        "1.75 Mbit/s": (rate(800) * mbit,),
        "34.88 Mbit/s": (rate(800, amplitude=True) * mbit,),
        "1.2 times": (rate(100, amplitude=True) / rate(800, amplitude=True),),
        "7.6 times": (rate(100) / rate(800),),
        # E5
        "1.30 dB": (gain_change_db,),
        # E6
        "1.10 GHz": (ref["f_data"] * ghz, broke["f_data"] * ghz),
        "0.585 GHz": (ref["f_energy"] * ghz, ref["f_opt"] * ghz, brute_force * ghz, wide["f_energy"] * ghz),
        "0.459 GHz": (wide["f_data"] * ghz, wide["f_opt"] * ghz),
        "2.40 GHz": (alone["f_data"] * ghz,),
        "1.06 GHz": (alone["f_energy"] * ghz,),
        "1.00 GHz": (alone["f_opt"] * ghz,),
        "-0.928 GHz": (broke["f_energy"] * ghz,),
        "0 GHz": (broke["f_opt"] * ghz,),
        "0.09 J": (broke["e_sense"] + broke["e_tx"], broke["energy"]),
        "0.27 Hz": (literal_k,),
        # E7
        "0 m": (separation_penalty_paper(10.0, cfg), separation_penalty_book(500.0, cfg)),
        "-40 m": (separation_penalty_book(10.0, cfg),),
        "-450 m": (separation_penalty_paper(500.0, cfg),),
        # E8
        "1.67 Mbit": (alone["local"] * mbit,),
        "0.97 Mbit": (ref["local"] * mbit,),
        "2.00 Mbit": (ref_computed * mbit,),
        "2.16 Mbit": (ref["sent"] * mbit,),
        "2.97 Mbit": (ref_total * mbit,),
        "56%": (100.0 * alone["local"] / ref_total,),
        # E9
        "3.23 Mbit": (wide["sent"] * mbit,),
        "5.00 Mbit": (wide_computed * mbit,),
        "0.77 Mbit": (wide["local"] * mbit,),
        "4.00 Mbit": ((wide["local"] + compute_terms(1.0)) * mbit, wide["sensed"] * mbit),
        "2.23 Mbit": ((wide["local"] + compute_terms(2.0)) * mbit,),
        # E11
        "0.00": tuple(float(a) for a in ours),
        "10.13": (float(paper_gae[0]),),
        "5.51": (float(paper_gae[1]),),
        "2.00": (float(paper_gae[2]),),
        # E12
        "80%": (100.0 * (epochs - 1) / epochs,),
        # E13
        "15 UAVs": (float(swapped_uavs - swapped_users),),
        "75%": (100.0 * (swapped_uavs - swapped_users) / swapped_uavs,),
        # E14
        "1008 parameters": (float(kan),),
        "119 parameters": (float(linear),),
        "8.5 times": (kan / linear,),
        "6615": (float(actors["ckan", "user"]),),
        "25598": (float(actors["cnn", "user"]),),
        "5966": (float(actors["mlp", "user"]),),
        "26171": (float(actors["ckan", "uav"]),),
        "85318": (float(actors["cnn", "uav"]),),
        "11926": (float(actors["mlp", "uav"]), float(trained["mlp", "uav"])),
        "6678": (float(actors["cnn-kanmatched", "user"]),),
        "25718": (float(actors["cnn-kanmatched", "uav"]),),
        "3319": (float(trained["ckan", "user"]),),
        "13662": (float(trained["cnn", "user"]),),
        "6926": (float(trained["mlp", "user"]),),
        "3286": (float(trained["cnn-kanmatched", "user"]),),
        "11163": (float(trained["ckan", "uav"]),),
        "26534": (float(trained["cnn", "uav"]),),
        "11238": (float(trained["cnn-kanmatched", "uav"]),),
        "0.48 times": (trained["ckan", "user"] / trained["mlp", "user"],),
        "0.94 times": (trained["ckan", "uav"] / trained["mlp", "uav"],),
        "0.24 times": (trained["ckan", "user"] / trained["cnn", "user"],),
        "0.42 times": (trained["ckan", "uav"] / trained["cnn", "uav"],),
        # E16, E17
        "6 actor networks": (float(networks),),
        "25 actor networks": (float(networks_unshared),),
        "20 numbers": (float(env.user_obs_dim),),
        "8 numbers": (float(env.user_action_dim + 1),),  # the paper's action: f_k as well
        # E15
        "168.49 J": (exact(0) * cfg.slot_s,),
        "355.02 J": (exact(30) * cfg.slot_s,),
        "25 agents": (float(cfg.num_users + cfg.num_uavs),),
        "7 numbers": (float(env.user_action_dim),),
        "43 numbers": (float(env.uav_action_dim),),
        # sourced N0
        "13.40 Mbit/s": (rate(100) * mbit,),
        "52.35 Mbit/s": (rate(100, thermal) * mbit,),
        "37.35 Mbit/s": (rate(800, thermal) * mbit,),
        "1.4 times": (rate(100, thermal) / rate(800, thermal),),
        "9.34 Mbit": (float(offloaded_bits(REF_XI1, REF_XI2, rate(800, thermal), thermal)) * mbit,),
        # choices
        "0.42": (float(fading.std()),),
        "173 Mbit": (best_mbit_per_joule,),
        "0.37": (ActorConfig().initial_std,),
        "0.134": (HAPPOConfig().actor_config().initial_std,),
        # the active bound of Theorem 1 under the heuristic's fixed partition
        "0.45": (active["xi"][0],),
        "0.275": (active["xi"][1],),
        "25600 user-slots": (float(active["user_slots"]),),
        "40.4%": (100.0 * active["share"][0],),
        "32.3%": (100.0 * active["share"][1],),
        "19.5%": (100.0 * active["share"][2],),
        "7.9%": (100.0 * active["share"][-1],),
        "6.4%": (100.0 * active["over_budget"], 100.0 * active["violation_rate_user_energy"]),
        # each UAV its own band
        "2.84 Mbit/s": (split_band * mbit,),
    }


def printed_value(text: str) -> tuple[float, int]:
    """The first number of ``text`` and its number of decimals."""
    match = PRINTED_NUMBER.search(text)
    assert match, f"no number in {text!r}"
    return float(match.group(0)), len(match.group(1) or "")


# ------------------------------------------------------------------ the bold numbers


def test_every_bold_number_is_recomputed_and_every_entry_is_printed():
    printed = bold_numbers(page_text()) | bold_numbers(decisions_text())
    known = set(computed_numbers())
    assert printed - known == set(), (
        f"bold numbers on the page that this test does not compute: {printed - known}"
    )
    assert known - printed == set(), f"entries of this test no longer on the page: {known - printed}"


@pytest.mark.parametrize("text", sorted(computed_numbers()))
def test_bold_number_is_the_computed_value_rounded(text):
    number, decimals = printed_value(text)
    for value in computed_numbers()[text]:
        assert math.isfinite(value), f"{text!r}: computed {value!r}"
        # the printed number must be the computed value rounded to the printed digits
        assert abs(number - value) <= 0.5 * 10.0**-decimals * (1 + 1e-9) + 1e-12 * abs(value), (
            f"page prints {text!r}, mcs computes {value!r}"
        )


def test_printed_flight_power_is_infinite_at_hover():
    cfg = ScenarioConfig()
    assert np.isinf(flight_power_paper(velocity(0.0), cfg))
    assert np.isinf(flight_power_high_speed_limit(velocity(0.0), cfg))
    assert "| 0 (hover) | **168.49 W** | infinite | infinite |" in page_text()


def test_gae_example_against_a_hand_computation():
    ours = gae_package()
    np.testing.assert_allclose(
        ours, gae_numpy(GAE_REWARDS, GAE_VALUES, GAE_NEXT_VALUES, GAE_GAMMA, GAE_LAMBDA), atol=1e-12
    )
    np.testing.assert_allclose(ours, 0.0, atol=1e-12)  # an exact critic: zero advantage
    paper = gae_numpy(GAE_REWARDS, GAE_VALUES, GAE_NEXT_VALUES, GAE_GAMMA, GAE_LAMBDA, paper_sign=True)
    # by hand: 2 V_2 = 2; 3.8 + 0.855 * 2 = 5.51; 5.42 + 0.855 * 5.51 = 10.13105
    np.testing.assert_allclose(paper, [10.13105, 5.51, 2.0], atol=1e-12)


def test_theorem1_shares_setting_as_the_page_says():
    shares = theorem1_active_bounds()
    assert shares["scheduled"] == 1.0, "the page says every user-slot of the heuristic is scheduled"
    assert math.isclose(sum(shares["share"].values()), 1.0)
    assert shares["over_budget"] == shares["violation_rate_user_energy"]  # over budget even at f = 0
    assert "on 64 validation episodes from `mcs.envs.evaluate.EVAL_SEED`" in " ".join(
        decisions_text().split()
    )


def test_reference_user_bounds_bind_as_the_page_says():
    cfg = ScenarioConfig()
    names = {0: "f_max", 1: "data", 2: "energy", -1: "infeasible"}
    cases = {
        "energy": reference_user(cfg, REF_BANDWIDTH_HZ),
        "data": reference_user(cfg, 2 * REF_BANDWIDTH_HZ),
        "f_max": reference_user(cfg, 0.0, scheduled=False),
        "infeasible": reference_user(cfg, REF_BANDWIDTH_HZ, budget_j=0.05),
    }
    for expected, case in cases.items():
        assert names[case["active"]] == expected
    assert cases["infeasible"]["energy"] > 0.05  # over budget even at f = 0


# ------------------------------------------------------------------ Theorem 1 on random instances


def test_theorem1_matches_a_grid_search_on_random_instances():
    cfg = ScenarioConfig()
    assert f"{THEOREM1_INSTANCES} random instances" in page_text()
    rng = np.random.default_rng(20250101)
    n = THEOREM1_INSTANCES
    xi1, xi2 = rng.uniform(0.01, 0.99, n), rng.uniform(0.01, 0.99, n)
    sensing, cycles = rng.uniform(5e6, 10e6, n), rng.uniform(100.0, 500.0, n)
    budget = rng.uniform(0.05, 0.25, n)
    scheduled = rng.random(n) < 0.7
    rate = rng.uniform(0.0, 40e6, n) * scheduled
    d_sensed = sensed_bits(xi1, sensing, cfg)
    d_offloaded = offloaded_bits(xi1, xi2, rate, cfg)
    e_sense = sensing_energy(d_sensed, cfg)
    e_tx = transmit_energy(xi1, xi2, cfg) * scheduled
    args = (d_sensed, d_offloaded, e_sense, e_tx, xi1, cycles, budget, cfg.user_cpu_hz, cfg)
    f_star = optimal_local_cpu(*args)
    active = local_cpu_bounds(*args)["active"]
    assert set(np.unique(active)) == {-1, 0, 1, 2}, "the instances should exercise every case"

    grid = np.linspace(0.0, cfg.user_cpu_hz, 4001)
    step = grid[1] - grid[0]
    for chunk in np.array_split(np.arange(n), 10):
        c = chunk[:, None]
        data_ok = local_bits(grid, xi1[c], cycles[c], cfg) + d_offloaded[c] <= d_sensed[c] * (1 + 1e-12)
        energy_ok = e_sense[c] + e_tx[c] + local_cpu_energy(grid, xi1[c], cfg) <= budget[c] * (1 + 1e-12)
        feasible = data_ok & energy_ok
        any_feasible = feasible.any(axis=1)
        best = np.where(feasible, grid, -np.inf).max(axis=1)
        chosen = f_star[chunk]
        # the closed form is the supremum of the feasible grid, within one grid step
        assert np.all(chosen[any_feasible] >= best[any_feasible] * (1 - 1e-9))
        assert np.all(chosen[any_feasible] - best[any_feasible] <= step * (1 + 1e-9))
        # no feasible frequency at all: the theorem returns 0
        assert np.all(chosen[~any_feasible] == 0.0)


# ------------------------------------------------------------------ E8 in the environment


def test_unscheduled_user_earns_local_computing_only_under_the_paper_reward():
    rewards = {}
    for mode in ("paper", "objective"):
        cfg = ScenarioConfig(user_reward=mode)
        env = VectorUAVMCS(cfg, num_envs=2, seed=3)
        env.reset(seed=3)
        K, U = env.num_users, env.num_uavs
        user_actions = np.zeros((2, K, env.user_action_dim))
        user_actions[..., 2:] = -1.0  # every relaxed beta = 0: nobody is scheduled; xi = (0.5, 0.5)
        uav_actions = np.zeros((2, U, env.uav_action_dim))
        step = env.step(user_actions, uav_actions)
        assert not step.info["scheduled"].any()
        np.testing.assert_allclose(step.info["processed_mbit"], 0.0, atol=1e-12)
        rewards[mode] = (step.user_rewards, step.info["local_mbit"])
    paper_rewards, local = rewards["paper"]
    assert np.all(local > 0.0)
    np.testing.assert_allclose(paper_rewards, local, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(rewards["objective"][0], 0.0, atol=1e-9)


# ------------------------------------------------------------------ the decision tables


def default_value(owner: str, name: str):
    objects = {
        "ScenarioConfig": ScenarioConfig(),
        "HAPPOConfig": HAPPOConfig(),
        "ActorConfig": ActorConfig(),
        "mcs.envs.vector_env": vector_env,
    }
    field, *keys = name.split(".")
    assert hasattr(objects[owner], field), f"{owner} has no {field}"
    value = getattr(objects[owner], field)
    for key in keys:  # HAPPOConfig.per_type.user.gamma: keys of a mapping field
        assert isinstance(value, dict) and key in value, f"{owner}.{name}: no {key!r} in {value!r}"
        value = value[key]
    return value


def decision_rows(text: str) -> list[tuple[str, str, str]]:
    """(owner, name, value cell) of every table row whose second cell names a default."""
    rows = []
    for line in text.splitlines():
        if not line.startswith("|"):
            continue
        cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
        if len(cells) < 3:
            continue
        match = DEFAULT_NAME.match(cells[1])
        if match:
            rows.append((match.group(1), match.group(2), cells[2]))
    return rows


def test_decision_tables_print_the_package_defaults():
    rows = decision_rows(decisions_text())
    assert len(rows) >= 60, f"only {len(rows)} rows name a default"
    assert len({(owner, name) for owner, name, _ in rows}) == len(rows), "a default is listed twice"
    for owner, name, cell in rows:
        value = default_value(owner, name)
        where = f"{owner}.{name}: page prints {cell!r}, default is {value!r}"
        if value is None or isinstance(value, dict):
            assert ast.literal_eval(cell.strip("`")) == value, where
        elif isinstance(value, bool):
            assert cell == str(value), where
        elif isinstance(value, str):
            assert cell == f'`"{value}"`', where
        elif isinstance(value, tuple) and value and all(isinstance(v, str) for v in value):
            assert re.findall(r'"(\w+)"', cell) == list(value), where
        else:
            expected = [float(v) for v in (value if isinstance(value, tuple) else (value,))]
            printed = [float(v) for v in TABLE_NUMBER.findall(cell)]
            assert len(printed) == len(expected), where
            assert all(math.isclose(p, e, rel_tol=1e-12) for p, e in zip(printed, expected, strict=True)), (
                where
            )


def test_errata_page_has_no_decision_tables():
    assert decision_rows(page_text()) == [], "the decision tables belong on book/decisions.md"


# fields of ScenarioConfig that the paper prints (listed in book/notation.md), and switches of
# experiments rather than modelling decisions
PAPER_FIELDS = {
    "num_users",
    "num_uavs",
    "area_x_m",
    "area_y_m",
    "num_slots",
    "slot_s",
    "sensing_rate_bps",
    "user_cycles_per_bit",
    "uav_cycles_per_bit",
    "user_cpu_hz",
    "uav_cpu_hz",
    "bandwidth_hz",
    "altitude_min_m",
    "altitude_max_m",
    "max_speed_mps",
    "max_accel_mps2",
    "blade_profile_power_w",
    "induced_power_w",
    "rotor_solidity",
}


def test_every_chosen_or_sourced_scenario_field_is_on_the_decisions_page():
    listed = {name for owner, name, _ in decision_rows(decisions_text()) if owner == "ScenarioConfig"}
    fields = {f.name for f in dataclasses.fields(ScenarioConfig)}
    assert PAPER_FIELDS <= fields
    assert listed | PAPER_FIELDS == fields, f"fields on neither list: {fields - listed - PAPER_FIELDS}"
    assert not listed & PAPER_FIELDS


def test_every_trainer_and_actor_field_is_on_the_decisions_page():
    rows = decision_rows(decisions_text())
    for owner, cls in (("HAPPOConfig", HAPPOConfig), ("ActorConfig", ActorConfig)):
        listed = {name.split(".")[0] for o, name, _ in rows if o == owner}
        fields = {f.name for f in dataclasses.fields(cls)}
        missing = fields - listed
        assert not missing, f"{owner} fields without a row on book/decisions.md: {sorted(missing)}"


# ------------------------------------------------------------------ results of the earlier prototype


def test_prototype_results_are_marked_and_point_at_a_remeasurement():
    assert "prototype" not in page_text().lower(), (
        "training results of the prototype belong on book/decisions.md"
    )
    notes = PROTOTYPE_NOTE.findall(decisions_text())
    assert len(notes) >= 7
    assert decisions_text().count("Measured with an earlier prototype") == len(notes) + 1  # + the page's note
    for note in notes:
        assert note.startswith(PROTOTYPE_OPENING), note[:80]
        assert not bold_numbers(note), f"a bold number would claim a recomputation: {note[:80]!r}"
        assert re.search(r"[Cc]hapters? \d+|tests/test_\w+\.py", note), (
            f"no re-measurement named: {note[:80]!r}"
        )
