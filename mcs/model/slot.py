"""One slot of :class:`mcs.envs.vector_env.VectorUAVMCS`, stage by stage.

``VectorUAVMCS.step`` runs the stages in the slot's order (book: Modelling decisions, 'One slot, in
order'): :func:`decide` (actions -> decisions), :func:`slot_outcome` (channels from the positions at
the start of the slot, data, Theorem 1, energies; draws the fading), :func:`move` (the UAVs'
kinematics and separation, the users' Gauss-Markov step; draws the users' noise),
:func:`check_constraints`, :func:`processed_mbit` (the metric), :func:`rewards` and
:func:`slot_info`. A stage reads the network ``net`` (its ``cfg``, generator ``rng``, ``index`` and
state arrays) and the earlier stages' results and changes nothing; the step then advances the
network. The generator is drawn in this order only, so a seed fixes the episodes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mcs.model.channel import large_scale_gain, link_distance, rician_power_gain, uplink_rate
from mcs.model.computing import local_bits, offloaded_bits, processed_bits, sensed_bits, uav_computed_bits
from mcs.model.config import ScenarioConfig
from mcs.model.energy import flight_power, local_cpu_energy, sensing_energy, transmit_energy, uav_cpu_energy
from mcs.model.layout import ObsLayout
from mcs.model.mobility import gauss_markov_step, uav_kinematics_step
from mcs.model.theorem1 import optimal_local_cpu

# xi in [eps, 1 - eps], the paper's open interval (0, 1) (book: Modelling decisions, 'From actions to
# decisions')
XI_EPS = 0.01
XI_GAIN = 1.0 - 2.0 * XI_EPS
ASSOCIATION_THRESHOLD = 0.5  # a user is scheduled when max_u beta_{k,u} >= 0.5
BITS_PER_MBIT = 1e6
# D_loc + D^t may exceed D^s by rounding when Theorem 1's data bound is active (~1e-9 bit at 1e7 bits);
# a data violation is counted only above this slack.
DATA_TOLERANCE_BITS = 1e-3
VIOLATION_NAMES = ("user_energy", "data", "uav_energy", "area", "separation", "uav_idle_cpu")


class BatchIndex:
    """Index arrays of a batch of ``E`` networks with ``K`` users and ``U`` UAVs, built once.

    A user's UAV is addressed by its flat (environment, UAV) index ``user_uav`` (E * K,):
    :meth:`of_user` reads a per-UAV array at every user's UAV, :meth:`sum_per_uav` sums a per-user
    array over each UAV's users.
    """

    def __init__(self, num_envs: int, layout: ObsLayout):
        E, K, U = num_envs, layout.num_users, layout.num_uavs
        self.num_envs, self.num_users, self.num_uavs = E, K, U
        self.uav_offset = (np.arange(E) * U)[:, None]  # flat index of (env e, UAV 0)
        # flat index of (env e, UAV 0, bandwidth weight of user k) in the (E, U, 3 + 2K) action
        self.weight_offset = (
            (np.arange(E) * U * layout.uav_action_dim)[:, None]
            + layout.uav_bandwidth_weights.start
            + np.arange(K)[None, :]
        )
        self.uav_action_dim = layout.uav_action_dim
        self.off_diagonal = 1.0 - np.eye(U)
        self.ones_u = np.ones(U)
        # bit u (from the top) marks "UAV u holds the maximum"; the highest set bit is the first maximum
        self.first_max_bits = 2.0 ** np.arange(U - 1, -1, -1) if U <= 52 else None

    def first_argmax(self, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(argmax, max)`` over the leading axis of ``values`` (U, E, K), ties to the lowest index.

        Equal to ``values.argmax(0)`` and ``values.max(0)``; numpy's arg-reductions over a short axis
        cost ~10x more than this elementwise form: mark the maxima, read them as the bits of one
        number (UAV 0 the highest bit) and take the position of its highest set bit with frexp.
        """
        top = values.max(axis=0)
        if self.first_max_bits is None:  # more UAVs than float64 bits: plain argmax
            return values.argmax(axis=0), top
        is_top = (values == top).reshape(len(values), -1)
        code = (self.first_max_bits @ is_top).reshape(top.shape)  # in [2^(U-1-u*), 2^(U-u*))
        return (len(values) - np.frexp(code)[1]).astype(np.intp), top

    def of_user(self, per_uav: np.ndarray, user_uav: np.ndarray) -> np.ndarray:
        """(E, K, ...) the entry of ``per_uav`` (E, U, ...) at every user's UAV."""
        rest = per_uav.shape[2:]
        return per_uav.reshape((self.num_envs * self.num_uavs,) + rest)[user_uav].reshape(
            (self.num_envs, self.num_users) + rest
        )

    def sum_per_uav(self, per_user: np.ndarray, user_uav: np.ndarray) -> np.ndarray:
        """(E, U) the sum of ``per_user`` (E, K) over each UAV's users."""
        size = self.num_envs * self.num_uavs
        return np.bincount(user_uav, weights=per_user.ravel(), minlength=size).reshape(
            self.num_envs, self.num_uavs
        )


@dataclass
class Decisions:
    """The slot's decisions, (E, K) per user unless noted."""

    xi1: np.ndarray
    xi2: np.ndarray
    best: np.ndarray  # the user's largest relaxed association, ties to the lowest UAV index
    scheduled: np.ndarray  # bool: that maximum is >= ASSOCIATION_THRESHOLD
    sched: np.ndarray  # scheduled as float64
    user_uav: np.ndarray  # (E * K,) flat (environment, UAV) index of each user's UAV
    bandwidth: np.ndarray  # B_{k,u}, Hz (0 when not scheduled)
    uav_cpu: np.ndarray  # f_{k,u}, Hz
    association: np.ndarray  # the user's UAV, -1 where it is not scheduled
    accel_action: np.ndarray  # (E, U, 3) clipped to [-1, 1]


def decide(user_raw: np.ndarray, uav_raw: np.ndarray, index: BatchIndex, cfg: ScenarioConfig) -> Decisions:
    """Raw actions (E, K, 2 + U), (E, U, 3 + 2K) -> decisions (book: 'From actions to decisions')."""
    K = index.num_users
    # action entry first: (2 + U, E, K), so the reductions over UAVs run over the leading axis
    user_x = np.array(user_raw.transpose(2, 0, 1), order="C")
    np.clip(user_x, -1.0, 1.0, out=user_x)
    user_x += 1.0
    user_x *= 0.5
    xi1 = XI_EPS + XI_GAIN * user_x[0]  # (E, K)
    xi2 = XI_EPS + XI_GAIN * user_x[1]
    best, top = index.first_argmax(user_x[2:])  # relaxed association beta_{k,u}, ties -> lowest u
    scheduled = top >= ASSOCIATION_THRESHOLD  # (E, K)
    sched = scheduled.astype(np.float64)
    user_uav = (best + index.uav_offset).ravel()  # flat (env, UAV) index of each user's UAV

    accel_action = np.clip(uav_raw[..., 0:3], -1.0, 1.0)
    # the weight UAV u gives user k, read at the user's own UAV (only these entries are mapped)
    weight_index = index.weight_offset + best * index.uav_action_dim
    uav_raw_flat = uav_raw.reshape(-1)
    weights = np.stack([uav_raw_flat[weight_index], uav_raw_flat[weight_index + K]])  # raw, (2, E, K)
    np.clip(weights, -1.0, 1.0, out=weights)
    weights += 1.0
    weights *= 0.5 * sched  # x = (a + 1) / 2; 0 for unscheduled users
    bw_weight, cpu_weight = weights[0], weights[1]
    # per-UAV sums over associated users, read back at each user: the normalisers of the splits
    members_k = index.of_user(index.sum_per_uav(sched, user_uav), user_uav)
    bw_sum_k = index.of_user(index.sum_per_uav(bw_weight, user_uav), user_uav)
    cpu_sum_k = index.of_user(index.sum_per_uav(cpu_weight, user_uav), user_uav)
    equal_share = sched / np.maximum(members_k, 1.0)  # equal split when the weights sum to 0
    bw_share = np.where(bw_sum_k > 0.0, bw_weight / np.where(bw_sum_k > 0.0, bw_sum_k, 1.0), equal_share)
    cpu_share = np.where(cpu_sum_k > 0.0, cpu_weight / np.where(cpu_sum_k > 0.0, cpu_sum_k, 1.0), equal_share)
    return Decisions(
        xi1=xi1,
        xi2=xi2,
        best=best,
        scheduled=scheduled,
        sched=sched,
        user_uav=user_uav,
        bandwidth=cfg.bandwidth_hz * bw_share,
        uav_cpu=cfg.uav_cpu_hz * cpu_share,
        association=np.where(scheduled, best, -1),
        accel_action=accel_action,
    )


@dataclass
class SlotOutcome:
    """Data (bit, and Mbit for the rewards) and energies (J) of the slot, (E, K) per user unless noted."""

    d_sensed: np.ndarray  # D^s
    d_offloaded: np.ndarray  # sum_u beta D^t
    d_local: np.ndarray  # D_loc
    d_computed: np.ndarray  # D^comp, before the UAV's budget is checked
    f_local: np.ndarray  # Theorem 1's f_k*, Hz
    user_energy: np.ndarray  # E_k
    uav_energy: np.ndarray  # (E, U) E_u
    sensed_mbit: np.ndarray
    offloaded_mbit: np.ndarray
    local_mbit: np.ndarray
    computed_mbit: np.ndarray
    served_mbit: np.ndarray  # sum_u beta (D_loc + D^comp), the paper-literal objective


@dataclass
class UserChain:
    """One slot of each user given its partition, its link and its constants (paper Sec. II), in bit, J
    and Hz: what :func:`slot_outcome` computes for the decisions and the oracles for any partition."""

    d_sensed: np.ndarray  # D^s
    d_offloaded: np.ndarray  # sum_u beta D^t
    d_local: np.ndarray  # D_loc
    d_computed: np.ndarray  # D^comp, before the UAV's budget is checked
    f_local: np.ndarray  # Theorem 1's f_k*, Hz
    user_energy: np.ndarray  # E_k


def user_chain(
    cfg,
    xi1,
    xi2,
    bandwidth,
    channel_gain,
    sensing_rate,
    user_cycles,
    energy_budget,
    uav_cpu,
    uav_cycles,
    sched=None,
) -> UserChain:
    """The chain from a user's partition to its data and energy: the uplink rate of its bandwidth share
    and channel gain, the sensed and offloaded data, the sensing and transmit energies (the latter
    only where ``sched`` is 1, when given), Theorem 1's local CPU frequency, the local data, the user's
    energy and what its UAV computes of it. Every argument broadcasts (an oracle passes a trailing
    axis of candidate partitions)."""
    rate = uplink_rate(bandwidth, channel_gain, cfg)  # 0 for unscheduled users (B = 0)
    d_sensed = sensed_bits(xi1, sensing_rate, cfg)
    d_offloaded = offloaded_bits(xi1, xi2, rate, cfg)  # sum_u beta D^t
    e_sense = sensing_energy(d_sensed, cfg)
    e_tx = transmit_energy(xi1, xi2, cfg)
    if sched is not None:
        e_tx = e_tx * sched  # sum_u beta E^t
    f_local = optimal_local_cpu(
        sensed_bits=d_sensed,
        offloaded_bits=d_offloaded,
        sensing_energy_j=e_sense,
        tx_energy_j=e_tx,
        xi1=xi1,
        cycles_per_bit=user_cycles,
        energy_budget_j=energy_budget,
        f_max_hz=cfg.user_cpu_hz,
        cfg=cfg,
    )
    d_local = local_bits(f_local, xi1, user_cycles, cfg)
    user_energy = e_sense + e_tx + local_cpu_energy(f_local, xi1, cfg)  # E_k
    d_computed = uav_computed_bits(uav_cpu, xi1, xi2, uav_cycles, cfg)  # 0 when f_{k,u} = 0
    return UserChain(d_sensed, d_offloaded, d_local, d_computed, f_local, user_energy)


def draw_fading(rng: np.random.Generator, net) -> np.ndarray:
    """(E, K) the slot's fading power gains ``|g_hat|^2``: the first draw of a step."""
    return rician_power_gain(rng, (net.index.num_envs, net.index.num_users), net.cfg)


def upcoming_fading(net) -> np.ndarray:
    """(E, K) the fading the next step of ``net`` will draw (:func:`draw_fading`), from a copy of its
    generator, which stays untouched: what a decision-maker that knows this slot's channel sees."""
    replay = np.random.Generator(type(net.rng.bit_generator)())
    replay.bit_generator.state = net.rng.bit_generator.state
    return draw_fading(replay, net)


def slot_outcome(net, decisions: Decisions) -> SlotOutcome:
    """Channels from the positions at the start of the slot with fresh fading, then the data, the
    local CPU frequency of Theorem 1 and the energies."""
    cfg, index, d = net.cfg, net.index, decisions
    uav_of_user = index.of_user(net.uav_position, d.user_uav)[:, :, None, :]  # (E, K, 1, 3)
    distance = link_distance(net.user_position[:, :, None, :], uav_of_user)[..., 0, 0]  # (E, K)
    channel_gain = large_scale_gain(distance, cfg) * draw_fading(net.rng, net)  # |g|^2 = G |g_hat|^2
    chain = user_chain(
        cfg,
        d.xi1,
        d.xi2,
        d.bandwidth,
        channel_gain,
        net.sensing_rate_bps,
        net.user_cycles_per_bit,
        net.user_energy_budget_j,
        d.uav_cpu,
        index.of_user(net.uav_cycles_per_bit, d.user_uav),
        sched=d.sched,
    )
    e_compute = uav_cpu_energy(d.uav_cpu, d.xi1, d.xi2, cfg)
    flight_energy = flight_power(net.uav_velocity, cfg) * cfg.slot_s  # E^p_u = P_u delta
    uav_energy = index.sum_per_uav(e_compute, d.user_uav)
    uav_energy += flight_energy  # E_u
    local_mbit, computed_mbit = chain.d_local / BITS_PER_MBIT, chain.d_computed / BITS_PER_MBIT
    return SlotOutcome(
        d_sensed=chain.d_sensed,
        d_offloaded=chain.d_offloaded,
        d_local=chain.d_local,
        d_computed=chain.d_computed,
        f_local=chain.f_local,
        user_energy=chain.user_energy,
        uav_energy=uav_energy,
        sensed_mbit=chain.d_sensed / BITS_PER_MBIT,
        offloaded_mbit=chain.d_offloaded / BITS_PER_MBIT,
        local_mbit=local_mbit,
        computed_mbit=computed_mbit,
        served_mbit=(local_mbit + computed_mbit) * d.sched,
    )


@dataclass
class Motion:
    """The positions the slot's motion produces and what the rewards need of it."""

    uav_position: np.ndarray  # (E, U, 3) at the end of the slot
    uav_velocity: np.ndarray  # (E, U, 3)
    uav_acceleration: np.ndarray  # (E, U, 3) the acceleration applied, m/s^2
    out_of_area: np.ndarray  # (E, U) m by which the unclamped motion left the area
    shortfall: np.ndarray  # (E, U) sum_{u' != u} max(d_min - ||q_u - q_u'||, 0) at the new positions
    user_state: tuple  # the users' (position, speed, direction, mean direction) of the next slot


def move(net, accel_action: np.ndarray) -> Motion:
    """The UAVs' kinematics and separation, then the users' Gauss-Markov step (draws ``net.rng``)."""
    cfg = net.cfg
    position, velocity, acceleration, out_of_area = uav_kinematics_step(
        net.uav_position, net.uav_velocity, accel_action, cfg
    )
    q = np.array(position.transpose(2, 0, 1), order="C")  # (3, E, U)
    gap = q[:, :, :, None] - q[:, :, None, :]  # (3, E, U, U)
    gap *= gap
    separation = np.sqrt(gap[0] + gap[1] + gap[2])  # ||q_u - q_u'||, (E, U, U)
    shortfall = np.maximum(cfg.min_separation_m - separation, 0.0) * net.index.off_diagonal
    user_state = gauss_markov_step(
        net.user_position, net.user_speed, net.user_direction, net.user_mean_direction, net.rng, cfg
    )
    return Motion(
        uav_position=position,
        uav_velocity=velocity,
        uav_acceleration=acceleration,
        out_of_area=out_of_area,
        shortfall=shortfall @ net.index.ones_u,
        user_state=user_state,
    )


@dataclass
class Constraints:
    """Which agents break which constraint this slot (bool masks; see ``VIOLATION_NAMES``)."""

    user_energy: np.ndarray  # (E, K)
    data: np.ndarray  # (E, K)
    uav_energy: np.ndarray  # (E, U)
    area: np.ndarray  # (E, U)
    separation: np.ndarray  # (E, U)
    uav_idle_cpu: np.ndarray  # (E, K) scheduled users given more UAV CPU than their uplink fed

    def counts(self) -> dict[str, np.ndarray]:
        """Name -> (E,) number of violating agents (users given idle CPU for ``uav_idle_cpu``)."""
        return {name: getattr(self, name).sum(axis=1) for name in VIOLATION_NAMES}

    def violating_agents(self) -> np.ndarray:
        """(E,) agents breaking a hard constraint (all but ``uav_idle_cpu``)."""
        return (self.user_energy | self.data).sum(axis=1) + (
            self.uav_energy | self.area | self.separation
        ).sum(axis=1)


def check_constraints(net, decisions: Decisions, outcome: SlotOutcome, motion: Motion) -> Constraints:
    """The slot's constraint checks; budgets with ``cfg.energy_tolerance_j`` of slack."""
    tolerance = net.cfg.energy_tolerance_j
    return Constraints(
        user_energy=outcome.user_energy > net.user_energy_budget_j + tolerance,
        data=outcome.d_local + outcome.d_offloaded > outcome.d_sensed + DATA_TOLERANCE_BITS,
        uav_energy=outcome.uav_energy > net.uav_energy_budget_j + tolerance,
        area=motion.out_of_area > 0.0,
        separation=motion.shortfall > 0.0,
        uav_idle_cpu=decisions.scheduled & (outcome.d_computed > outcome.d_offloaded),
    )


def processed_mbit(
    index: BatchIndex, decisions: Decisions, outcome: SlotOutcome, constraints: Constraints
) -> np.ndarray:
    """(E, K) the processed-data metric (book: 'The processed-data metric'): D^t capped at D^s,
    D^comp at D^t, 0 for a user over its budget or not scheduled, no computing by a UAV over its budget."""
    uav_over = index.of_user(constraints.uav_energy, decisions.user_uav)
    d_computed_ok = np.where(uav_over, 0.0, outcome.d_computed)
    d_processed = processed_bits(outcome.d_local, outcome.d_offloaded, outcome.d_sensed, d_computed_ok)
    return np.where(decisions.scheduled & ~constraints.user_energy, d_processed, 0.0) / BITS_PER_MBIT


def rewards(net, decisions: Decisions, outcome: SlotOutcome, motion: Motion) -> tuple[np.ndarray, np.ndarray]:
    """(user rewards (E, K), UAV rewards (E, U)) in Mbit; F(x, 0, b) = -max(x - b, 0) for x >= 0."""
    cfg, index, o = net.cfg, net.index, outcome
    over_compute_mbit = np.maximum(o.computed_mbit - o.offloaded_mbit, 0.0)  # D^comp beyond D^t
    # objective-aligned: D_loc only when scheduled; the paper's printed reward counts it always
    user_gain = o.served_mbit if cfg.user_reward == "objective" else o.local_mbit + o.computed_mbit
    user_rewards = (
        user_gain
        - cfg.penalty_user_energy * np.maximum(o.user_energy - net.user_energy_budget_j, 0.0)  # P^e_k
        - cfg.penalty_user_data * np.maximum(o.local_mbit + o.offloaded_mbit - o.sensed_mbit, 0.0)  # P^c_k
        - cfg.penalty_user_compute * over_compute_mbit  # P^t_k
    )
    uav_rewards = (
        index.sum_per_uav(o.served_mbit, decisions.user_uav)
        - cfg.penalty_uav_energy * np.maximum(o.uav_energy - net.uav_energy_budget_j, 0.0)  # P^e_u
        - cfg.penalty_uav_compute * index.sum_per_uav(over_compute_mbit, decisions.user_uav)  # P^t_u
        - cfg.penalty_area * motion.out_of_area  # P^r_u
        - cfg.penalty_separation * motion.shortfall  # P^c_u
    )
    return user_rewards, uav_rewards


def slot_info(
    decisions: Decisions,
    outcome: SlotOutcome,
    motion: Motion,
    constraints: Constraints,
    user_processed: np.ndarray,
) -> dict:
    """The step's info dict (keys in the :mod:`mcs.envs.vector_env` docstring)."""
    d, o = decisions, outcome
    return {
        "processed_mbit": user_processed.sum(axis=1),
        "objective_mbit": o.served_mbit.sum(axis=1),
        "user_processed_mbit": user_processed,
        "violations": constraints.counts(),
        "violating_agents": constraints.violating_agents(),
        "scheduled": d.scheduled,
        "association": d.association,
        "xi": np.stack([d.xi1, d.xi2], axis=-1),
        "local_cpu_hz": o.f_local,
        "bandwidth_hz": d.bandwidth,
        "uav_cpu_hz": d.uav_cpu,
        "user_energy_j": o.user_energy,
        "uav_energy_j": o.uav_energy,
        "sensed_mbit": o.sensed_mbit,
        "offloaded_mbit": o.offloaded_mbit,
        "local_mbit": o.local_mbit,
        "computed_mbit": o.computed_mbit,
        "uav_acceleration": motion.uav_acceleration,
        "out_of_area_m": motion.out_of_area,
    }
