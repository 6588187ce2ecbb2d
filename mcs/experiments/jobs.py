"""What the experiments are: the figures' methods and job lists, and the budgets. What each method
is and does is registered in :mod:`mcs.experiments.methods`.

A *job* is one (method, scenario, seed, budget): configuration and seed in, one result record out
(:func:`mcs.experiments.run_job <mcs.experiments.run.run_job>`). Figures expand into jobs; jobs shared by
several figures (the default scenario appears in Fig. 3-6) run once.
"""

from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import dataclass

from mcs.agents.train import PAPER_EPISODES
from mcs.core.seeds import check_seeds
from mcs.experiments.methods import METHODS as METHOD_REGISTRY
from mcs.model.config import LARGE_NETWORK, ScenarioConfig, at_paper_density

LEARNED_METHODS = ("ckan-happo", "cnn-happo", "mlp-happo")
BASELINE_METHODS = ("random", "heuristic", "sb3-ppo")
METHODS = LEARNED_METHODS + BASELINE_METHODS
# The KAN head against a parameter-matched MLP head: a control run, not a figure method.
CONTROL_METHODS = ("cnnmatched-happo",)
#: The methods mixed at evaluation, with no training of their own -> (users' policy, UAVs' policy),
#: each the stored policy of that method's job with the same seed at the same point.
MIXED_METHODS = {
    "ckan-users+heuristic-uavs": ("ckan-happo", "heuristic"),
    "heuristic-users+ckan-uavs": ("heuristic", "ckan-happo"),
}
# How far from optimal (chapter 11), computed from the episodes and the stored policies, no training:
# the upper bound of every test episode at a point (seed 0 only: it depends on no seed), and the
# oracles on the UAV trajectories of each of ORACLE_SOURCES' stored policies of the same seed.
ANALYSIS_METHODS = ("upper-bound", "oracles")
ORACLE_SOURCES = ("heuristic",) + LEARNED_METHODS
#: In the order `reproduce` runs them, the curves and chapter 9's studies first, then the sweeps.
FIGURES = ("3", "4", "ablations", "5", "6", "optimality")
# Figures that run only when asked for by name (`--figure large`), never in the default list.
EXTRA_FIGURES = ("large",)
# The large-network study's methods: the three HAPPO variants, the heuristic and random, each at the
# paper's network and at the one of LARGE_NETWORKS, both with LARGE_STUDY_STATE.
LARGE_METHODS = LEARNED_METHODS + ("heuristic", "random")
#: The compact state (ScenarioConfig.compact_state) cuts a learned job's training at the large network
#: 3 to 8 times; the study uses it at both networks so that only the network differs between its two points
#: (book: Modelling decisions, "A network five times larger").
LARGE_STUDY_STATE = {"compact_state": True}
# Chapter 9's sensitivity and design studies of CKAN-HAPPO at the default scenario: trainer
# overrides (HAPPOConfig fields) per study, beside the unchanged default. The per-type learning rates
# are under their older flat names (mcs.agents.happo.OLDER_SPELLINGS), the names of the jobs (make_job).
ABLATIONS = {
    "shared-critic": {"critic": "shared"},
    "lr-x0.3": {"actor_lr_users": 3e-4, "actor_lr_uavs": 3e-5},
    "lr-x3": {"actor_lr_users": 3e-3, "actor_lr_uavs": 3e-4},
    # HAPPO's premise: no sequential correction (M = 1, simultaneous updates) ...
    "no-sequential-correction": {"sequential_correction": False},
    # ... and every user its own network and its own block (the paper's "each agent its own actor").
    "separate-user-actors": {"share_actor_types": ()},
}

# Fig. 5: the number of UAVs at K = 20; Fig. 6: the UAV CPU frequency at K = 20, U = 5 (the paper's text
# for Fig. 6 swaps the two counts; book: Modelling decisions, "Figures and intervals").
FIG5_NUM_UAVS = (1, 2, 3, 4, 5, 6)
FIG6_UAV_CPU_HZ = (2e9, 4e9, 6e9, 8e9, 10e9)
# The scenario of the large network per budget: five times the paper's (mcs.model.config.LARGE_NETWORK),
# and in the smoke budget a network only a little larger than the paper's, with the same 5 users
# per UAV and the same rule for the area, so that the pipeline runs in a test.
LARGE_NETWORKS = {"paper": LARGE_NETWORK, "smoke": at_paper_density(30, 6)}


@dataclass(frozen=True)
class Budget:
    """How much training and evaluation one job gets."""

    name: str
    episodes: int  # training episodes of every learned method (SB3 PPO gets the same env-steps)
    num_envs: int  # parallel environments during training
    eval_episodes: int  # mean-action evaluation episodes, on the validation and on the test streams
    curve_seeds: int  # seeds of Fig. 3 and Fig. 4
    point_seeds: int  # seeds of every point of Fig. 5 and Fig. 6
    heuristic_episodes: int  # validation episodes per grid point of the heuristic's time-partition search
    fig5_num_uavs: tuple[int, ...] = FIG5_NUM_UAVS  # the x values of Fig. 5
    fig6_uav_cpu_hz: tuple[float, ...] = FIG6_UAV_CPU_HZ  # the x values of Fig. 6


#: The budgets of the experiments by name, ``paper`` (the figures') and ``smoke`` (a whole pipeline in
#: a test); :class:`Budget` says what each holds.
BUDGETS = {
    # The budget the figures use: long enough for the processed-Mbit curve to flatten (see
    # `python -m benchmarks.bench train --report`).
    "paper": Budget(
        "paper",
        episodes=PAPER_EPISODES,
        num_envs=32,
        eval_episodes=64,
        curve_seeds=5,
        point_seeds=5,
        heuristic_episodes=64,
    ),
    # Everything shrunk so the whole pipeline runs in a test.
    "smoke": Budget(
        "smoke",
        episodes=16,
        num_envs=8,
        eval_episodes=4,
        curve_seeds=2,
        point_seeds=1,
        heuristic_episodes=4,
        fig5_num_uavs=(2, 5),
        fig6_uav_cpu_hz=(4e9, 8e9),
    ),
}


@dataclass(frozen=True)
class Job:
    """One training-and-evaluation run, self-contained.

    ``budget`` names one of :data:`~mcs.experiments.jobs.BUDGETS`, or is a :class:`Budget` of its own (a
    benchmark's runs, never written as records of the reproduction). ``trainer`` holds HAPPOConfig overrides
    for a HAPPO method, keyword arguments of :func:`mcs.baselines.sb3.train_sb3_ppo` for SB3 PPO.
    """

    method: str
    scenario: tuple[tuple[str, object], ...]  # ScenarioConfig overrides, sorted by name
    seed: int
    budget: str | Budget
    trainer: tuple[tuple[str, object], ...] = ()  # trainer overrides, sorted by name

    def __post_init__(self) -> None:
        if self.method not in METHOD_REGISTRY:
            raise ValueError(f"Job.method must be one of {tuple(METHOD_REGISTRY)}, got {self.method!r}")
        if self.trainer and not METHOD_REGISTRY[self.method].overrides:
            raise ValueError(f"Job.trainer overrides need a method that trains, got {self.method!r}")
        if not isinstance(self.budget, Budget) and self.budget not in BUDGETS:
            raise ValueError(f"Job.budget must be one of {tuple(BUDGETS)} or a Budget, got {self.budget!r}")
        if isinstance(self.budget, Budget) and BUDGETS.get(self.budget.name, self.budget) != self.budget:
            raise ValueError(
                f"Job.budget: a Budget of its own needs a name not in {tuple(BUDGETS)}, "
                f"got {self.budget.name!r}"
            )
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"Job.seed must be a non-negative integer, got {self.seed!r}")
        check_seeds("training", [self.seed])
        self.config()  # validates the overrides

    def config(self) -> ScenarioConfig:
        return ScenarioConfig(**dict(self.scenario))

    @property
    def spec(self) -> Budget:
        """The job's budget itself."""
        return self.budget if isinstance(self.budget, Budget) else BUDGETS[self.budget]

    @property
    def name(self) -> str:
        """A file-system-safe, unique, readable name."""
        pairs = self.scenario + self.trainer
        label = "-".join(f"{k}={_format_value(v)}" for k, v in pairs) or "default"
        # the digest keeps names unique when the readable label is ambiguous; without trainer overrides
        # it is the digest of the scenario alone, so names stay stable
        key = repr(self.scenario) if not self.trainer else repr((self.scenario, self.trainer))
        digest = hashlib.sha1(key.encode()).hexdigest()[:6]
        return f"{self.spec.name}__{self.method}__{label}__{digest}__seed{self.seed}"

    def to_dict(self) -> dict:
        return {
            "method": self.method,
            "scenario": dict(self.scenario),
            "trainer": dict(self.trainer),
            "seed": self.seed,
            "budget": self.spec.name,
        }


def _format_value(value) -> str:
    if isinstance(value, tuple):
        return "+".join(map(str, value)) or "none"
    if isinstance(value, float) and value >= 1e6:
        return f"{value / 1e9:g}GHz" if value >= 1e9 else f"{value:g}"
    return str(value)


def make_job(method: str, seed: int, budget: str | Budget, trainer: dict | None = None, **scenario) -> Job:
    """A job; list values (as JSON gives them back) become tuples, so a record's fields remake its name.
    A HAPPO method's per-type settings of users and UAVs are named as :func:`job_trainer` names them."""

    def frozen(items):
        return tuple(sorted((k, tuple(v) if isinstance(v, list) else v) for k, v in items))

    return Job(
        method=method,
        scenario=frozen(scenario.items()),
        seed=seed,
        budget=budget,
        trainer=frozen(job_trainer(method, trainer or {}).items()),
    )


def job_trainer(method: str, trainer: dict) -> dict:
    """``trainer`` as a job of ``method`` names it: spelled by the method's own
    :attr:`~mcs.experiments.methods.Method.spell_overrides` where it has one (the HAPPO methods' per-type
    settings under the older flat names the committed jobs carry), as given otherwise."""
    registered = METHOD_REGISTRY.get(method)
    if registered is None or registered.spell_overrides is None:
        return dict(trainer)
    return registered.spell_overrides(trainer)


def figure_jobs(
    figure: str,
    budget: str,
    seeds: int | None = None,
    methods: tuple[str, ...] = METHODS,
    base: dict | None = None,
) -> list[Job]:
    """The jobs one figure needs. ``seeds`` overrides the budget's number of seeds; ``base`` (ScenarioConfig
    fields) changes the scenario every job starts from (a sweep still sets its own parameter)."""
    if figure not in FIGURES + EXTRA_FIGURES:
        raise ValueError(f"figure must be one of {FIGURES + EXTRA_FIGURES}, got {figure!r}")
    spec = BUDGETS[budget]
    start = scenario_overrides(base or {})
    if figure == "large":  # every method of LARGE_METHODS asked for, at both networks of the study
        n = seeds or spec.point_seeds
        first = sorted(
            LARGE_METHODS, key=lambda m: m in LEARNED_METHODS
        )  # the quick ones (no training) first
        return [
            make_job(m, s, budget, **point)
            for point in large_study_points(budget, base).values()
            for m in first
            if m in methods
            for s in range(n)
        ]
    if figure in ("3", "4"):  # reward curves of the three HAPPO variants at the default scenario
        n = seeds or spec.curve_seeds
        return [make_job(m, s, budget, **start) for m in LEARNED_METHODS if m in methods for s in range(n)]
    if figure == "ablations":  # CKAN-HAPPO variants, the matched-MLP-head control and the mixed policies
        n = seeds or spec.point_seeds
        jobs = [
            make_job("ckan-happo", s, budget, trainer=overrides, **start)
            for overrides in ABLATIONS.values()
            for s in range(n)
        ]
        jobs += [make_job(m, s, budget, **start) for m in CONTROL_METHODS for s in range(n)]
        sources = sorted({m for pair in MIXED_METHODS.values() for m in pair})  # what the mixed ones load
        return jobs + [
            make_job(m, s, budget, **start) for m in sources + list(MIXED_METHODS) for s in range(n)
        ]
    n = seeds or spec.point_seeds
    if figure == "optimality":  # the bound at every point of Fig. 5 and 6, the oracles at the default one
        bounds = [make_job("upper-bound", 0, budget, **point) for point in sweep_points(spec, base=base)]
        oracles = [make_job(m, s, budget, **start) for m in ORACLE_SOURCES + ("oracles",) for s in range(n)]
        return bounds + oracles
    jobs = []
    for point in sweep_points(spec, figure, base):
        jobs += [make_job(m, s, budget, **point) for m in methods for s in range(n)]
    return jobs


def large_study_points(budget: str, base: dict | None = None) -> dict[str, dict]:
    """The two points of the large-network study, ``{"K=20, U=5": overrides, "K=100, U=20": overrides}``:
    the paper's network and the budget's large one, both with :data:`~mcs.experiments.jobs.LARGE_STUDY_STATE`,
    starting from ``base`` (:func:`scenario_overrides`)."""
    points = {}
    for network in ({}, LARGE_NETWORKS[budget]):
        overrides = scenario_overrides({**(base or {}), **network, **LARGE_STUDY_STATE})
        cfg = ScenarioConfig(**overrides)
        points[f"K={cfg.num_users}, U={cfg.num_uavs}"] = overrides
    return points


def policy_committed(job: Job) -> bool:
    """Whether the repository commits the stored policy of ``job``'s record: every job's but the learned
    methods' at the large network of :func:`large_study_points`, whose fifteen policies would nearly
    double ``book/results`` (book: Reproducing the book, "The result files"). Their records and curves
    are committed; ``reproduce --figure large`` writes the policies into its ``--out``."""
    if job.method not in LEARNED_METHODS or job.spec.name not in LARGE_NETWORKS:
        return True
    return dict(job.scenario) != list(large_study_points(job.spec.name).values())[-1]


def scenario_overrides(values: dict) -> dict:
    """``values`` without the entries equal to the paper's scenario: a job at the default scenario is
    written with no overrides, so the jobs it shares with other figures have one name. Unknown fields
    raise ``ValueError``."""
    default = ScenarioConfig()
    unknown = sorted(set(values) - {f.name for f in dataclasses.fields(ScenarioConfig)})
    if unknown:
        raise ValueError(f"not ScenarioConfig fields: {unknown}")
    return {k: v for k, v in values.items() if getattr(default, k) != v}


def sweep_points(spec: Budget, figure: str | None = None, base: dict | None = None) -> list[dict]:
    """The scenario overrides of the points of Fig. 5, of Fig. 6, or (``None``) of both, each once,
    starting from ``base`` (:func:`scenario_overrides`)."""
    points = []
    if figure in ("5", None):
        points += [{"num_uavs": u} for u in spec.fig5_num_uavs]
    if figure in ("6", None):
        points += [{"uav_cpu_hz": f} for f in spec.fig6_uav_cpu_hz]
    unique = []
    for point in points:
        overrides = scenario_overrides({**(base or {}), **point})
        if overrides not in unique:
            unique.append(overrides)
    return unique


def all_jobs(
    figures: tuple[str, ...],
    budget: str,
    seeds: int | None = None,
    methods: tuple[str, ...] | None = None,
    base: dict | None = None,
) -> list[Job]:
    """The union of the figures' jobs, each once, in a stable order (the default scenario's first, the
    jobs that load other jobs' policies last); only ``methods``' jobs if given; every job starting
    from the scenario ``base`` (:func:`figure_jobs`)."""
    if methods is not None and (not methods or any(m not in METHOD_REGISTRY for m in methods)):
        raise ValueError(
            f"methods must be a non-empty selection of {tuple(METHOD_REGISTRY)}, got {methods!r}"
        )
    start = scenario_overrides(base or {})
    seen: dict[str, Job] = {}
    for figure in figures:
        for job in figure_jobs(figure, budget, seeds, base=base):
            if methods is None or job.method in methods:
                seen.setdefault(job.name, job)
    return sorted(seen.values(), key=lambda job: (bool(sources(job)), dict(job.scenario) != start))


def sources(job: Job) -> list[Job]:
    """The jobs whose stored policies ``job`` reads (none for a job that trains or evaluates its own;
    :attr:`mcs.experiments.methods.Method.sources`)."""
    return list(METHOD_REGISTRY[job.method].source_jobs(job).values())


def mixed_sources(job: Job) -> dict[str, Job]:
    """The jobs whose stored policies a mixed job combines: ``{"users": job, "uavs": job}``."""
    users, uavs = MIXED_METHODS[job.method]
    scenario = dict(job.scenario)
    return {
        "users": make_job(users, job.seed, job.budget, **scenario),
        "uavs": make_job(uavs, job.seed, job.budget, **scenario),
    }


def job_from_record(record: dict) -> Job:
    """The job a result record was made by (its method, overrides, seed and budget)."""
    missing = [key for key in ("job", "method", "seed", "budget", "scenario", "trainer") if key not in record]
    if missing:
        raise ValueError(f"result record lacks the key(s) {missing}")
    job = make_job(
        record["method"], record["seed"], record["budget"], trainer=record["trainer"], **record["scenario"]
    )
    if job.name != record["job"]:
        raise ValueError(f"result record names job {record['job']!r}, but its fields make {job.name!r}")
    return job
