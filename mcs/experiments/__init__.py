"""The paper's experiments as independent, resumable jobs (book: Modelling decisions, 'Figures and
intervals').

A *job* is one (method, scenario, seed, budget): configuration and seed in, one result record out,
with the trained policy and the training curves beside it (:mod:`mcs.experiments.records`). The modules:

- :mod:`~mcs.experiments.methods`: the registry of methods (:class:`~mcs.experiments.methods.Method`,
  :func:`~mcs.experiments.methods.register_method`) and of stored policies' kinds; the experiments' own
  methods register themselves in :mod:`~mcs.experiments.happo_methods`,
  :mod:`~mcs.experiments.baseline_methods` and :mod:`~mcs.experiments.derived_methods`, imported here;
- :mod:`~mcs.experiments.jobs`: the figures' methods, the budgets, :class:`~mcs.experiments.jobs.Job` and the
  figures' job lists;
- :mod:`~mcs.experiments.run`: one job, trained and evaluated (:func:`~mcs.experiments.run.run_job`);
- :mod:`~mcs.experiments.reproduction`: lists of jobs, here or in worker processes
  (:func:`~mcs.experiments.reproduction.run_all`), and the resumable reproduction
  (:func:`~mcs.experiments.reproduction.reproduce`);
- :mod:`~mcs.experiments.results`: the records read back, their cost,
  :func:`~mcs.experiments.results.rerun_check`, :func:`~mcs.experiments.results.reevaluation_check`;
- :mod:`~mcs.experiments.provenance`: the commit and the machine, and the benchmark reports' writer;
- :mod:`~mcs.experiments.cli`: ``python -m mcs reproduce`` and ``python -m mcs rerun``.

A record has the keys ``job``, ``commit``, ``config``, ``scenario``, ``trainer``, ``trainer_config``,
``seed``, ``seeds`` (``training``, ``validation``, ``test``), ``budget``, ``budget_spec``, ``method``,
``wall_s`` and ``cpu_s`` (the job's wall and CPU seconds), ``machine``, ``policy``, ``validation`` and
``evaluation`` (the test episodes), ``curves_file`` for a method that trains, and ``resumed`` for a HAPPO
job that went on from its checkpoint (:mod:`~mcs.experiments.run`). An analysis job (the
upper bound of a point's test episodes, the oracles on stored policies' UAV trajectories) has
``bound`` or ``oracles`` instead of ``policy``, ``validation`` and ``evaluation``.
"""

from mcs.core.atomic import write_json_atomic  # importable from here as before
from mcs.experiments import baseline_methods, derived_methods, happo_methods  # noqa: F401  (they register)
from mcs.experiments.cli import add_reproduce_arguments, add_rerun_arguments, cmd_reproduce, cmd_rerun
from mcs.experiments.jobs import (
    ABLATIONS,
    ANALYSIS_METHODS,
    BASELINE_METHODS,
    BUDGETS,
    CONTROL_METHODS,
    EXTRA_FIGURES,
    FIG5_NUM_UAVS,
    FIG6_UAV_CPU_HZ,
    FIGURES,
    LARGE_METHODS,
    LARGE_NETWORKS,
    LARGE_STUDY_STATE,
    LEARNED_METHODS,
    METHODS,
    MIXED_METHODS,
    ORACLE_SOURCES,
    Budget,
    Job,
    all_jobs,
    figure_jobs,
    job_from_record,
    large_study_points,
    make_job,
    mixed_sources,
    policy_committed,
    scenario_overrides,
    sources,
    sweep_points,
)
from mcs.experiments.methods import (
    Method,
    PolicyKind,
    Trained,
    get_method,
    register_method,
    register_policy_kind,
)
from mcs.experiments.provenance import git_commit, machine_info, write_report
from mcs.experiments.reproduction import is_done, jobs_to_run, reproduce, run_all
from mcs.experiments.results import (
    DEFAULT_RESULTS_DIR,
    PARTS,
    RERUN_KEYS,
    RUNS_DIR,
    compute_time,
    cost_by_part,
    load_report,
    load_results,
    reevaluate,
    reevaluation_check,
    rerun_check,
    seed_means,
)
from mcs.experiments.run import SPLITS, JobContext, run_job

__all__ = [
    "ABLATIONS",
    "ANALYSIS_METHODS",
    "BASELINE_METHODS",
    "BUDGETS",
    "CONTROL_METHODS",
    "DEFAULT_RESULTS_DIR",
    "EXTRA_FIGURES",
    "FIG5_NUM_UAVS",
    "FIG6_UAV_CPU_HZ",
    "FIGURES",
    "LARGE_METHODS",
    "LARGE_NETWORKS",
    "LARGE_STUDY_STATE",
    "LEARNED_METHODS",
    "METHODS",
    "MIXED_METHODS",
    "ORACLE_SOURCES",
    "PARTS",
    "RERUN_KEYS",
    "RUNS_DIR",
    "SPLITS",
    "Budget",
    "Job",
    "JobContext",
    "Method",
    "PolicyKind",
    "Trained",
    "add_reproduce_arguments",
    "add_rerun_arguments",
    "all_jobs",
    "cmd_reproduce",
    "cmd_rerun",
    "compute_time",
    "cost_by_part",
    "figure_jobs",
    "get_method",
    "git_commit",
    "large_study_points",
    "is_done",
    "job_from_record",
    "jobs_to_run",
    "load_report",
    "load_results",
    "machine_info",
    "make_job",
    "mixed_sources",
    "policy_committed",
    "reevaluate",
    "reevaluation_check",
    "register_method",
    "register_policy_kind",
    "reproduce",
    "rerun_check",
    "run_all",
    "run_job",
    "scenario_overrides",
    "seed_means",
    "sources",
    "sweep_points",
    "write_json_atomic",
    "write_report",
]
