"""The registry of methods (mcs.experiments.methods): every method the experiments run is registered
with what it needs, and a method registered in a module of its own goes through a job, its record, the
evaluation, a table and a figure with no other edit."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pytest  # noqa: E402

from mcs.envs.evaluate import evaluate  # noqa: E402
from mcs.experiments import (  # noqa: E402
    ANALYSIS_METHODS,
    CONTROL_METHODS,
    METHODS,
    MIXED_METHODS,
    SPLITS,
    all_jobs,
    load_results,
    make_job,
    run_job,
    sources,
)
from mcs.experiments.methods import (  # noqa: E402
    METHODS as REGISTERED,
)
from mcs.experiments.methods import (  # noqa: E402
    POLICY_KINDS,
    Method,
    PolicyKind,
    bar_order,
    get_method,
    label,
    register_method,
    style,
)
from mcs.experiments.records import load_record_policy, read_record, write_record  # noqa: E402
from mcs.reports import plotting, report  # noqa: E402


@pytest.fixture
def toy_method():
    """tests/toy_method.py imported afresh (it registers on import), and its registrations removed after."""
    sys.modules.pop("toy_method", None)
    module = importlib.import_module("toy_method")
    yield module
    REGISTERED.pop("toy-constant", None)
    POLICY_KINDS.pop("toy-constant", None)
    sys.modules.pop("toy_method", None)


def test_every_method_of_the_figures_is_registered_with_a_label_and_its_kind_of_job():
    for name in METHODS + CONTROL_METHODS + tuple(MIXED_METHODS) + ANALYSIS_METHODS:
        method = get_method(name)
        assert method.label and method.is_analysis == (name in ANALYSIS_METHODS)
    assert bar_order() == (
        "ckan-happo",
        "cnn-happo",
        "mlp-happo",
        "cnnmatched-happo",
        "heuristic",
        "sb3-ppo",
        "random",
    )
    assert {label(m) for m in ("ckan-happo", "sb3-ppo")} == {"CKAN-HAPPO", "SB3 PPO (centralised)"}
    assert style("heuristic") == {"color": "k", "marker": "D", "ls": "--"}
    # what reproduce runs last: the methods that read other jobs' stored policies
    assert {name for name, m in REGISTERED.items() if m.sources is not None} == {*MIXED_METHODS, "oracles"}
    assert [j.method for j in sources(make_job("ckan-users+heuristic-uavs", 0, "smoke"))] == [
        "ckan-happo",
        "heuristic",
    ]


def test_a_method_is_refused_where_its_registration_is_incomplete_or_taken():
    with pytest.raises(ValueError, match="exactly one of train and analyse"):
        Method("half", "half")
    with pytest.raises(ValueError, match="record_key"):
        Method("bound-like", "b", analyse=lambda context: {})
    with pytest.raises(ValueError, match="without '__'"):
        Method("a__b", "a", train=lambda context: None)
    with pytest.raises(ValueError, match="already registered"):
        register_method(Method("heuristic", "again", train=lambda context: None))
    with pytest.raises(ValueError, match="method must be one of"):
        get_method("no-such-method")
    with pytest.raises(ValueError, match="Job.method must be one of"):
        make_job("no-such-method", 0, "smoke")


def test_a_method_registered_in_its_own_module_runs_through_a_job_record_table_and_figure(
    tmp_path, toy_method
):
    job = make_job("toy-constant", 0, "smoke")
    assert all_jobs(("3",), "smoke", methods=("toy-constant",)) == []  # in no figure unless a figure lists it
    record, curves, stored = run_job(job, commit="test", out_dir=tmp_path)
    assert record["method"] == "toy-constant" and curves == {} and record["seeds"]["training"] == []
    path = write_record(tmp_path, record, curves, stored)
    assert read_record(path)["policy"] == {"kind": "toy-constant", "user_action": 0.25, "uav_action": -0.5}

    # the stored policy is rebuilt by the method's own kind, and scores what the record says
    records = load_results(tmp_path)
    policy = load_record_policy(records[0], tmp_path)
    assert isinstance(policy, toy_method.ConstantPolicy) and float(policy.uav_action) == -0.5
    again = evaluate(policy, job.config(), episodes=job.spec.eval_episodes, seed=SPLITS["validation"])
    assert again["processed_mbit_episodes"] == record["validation"]["processed_mbit_episodes"]
    assert record["evaluation"]["processed_mbit_mean"] != record["validation"]["processed_mbit_mean"]

    # a table and a figure show it under its label and in its style, with no other edit
    table = report.method_table(records, ("toy-constant",))
    assert table.rows[0][0] == "toy constant" and table.rows[0][1] == "1"
    assert "toy-constant" in bar_order()
    bars = plotting.record_bars(records)
    assert [b[0] for b in bars] == ["toy-constant"]
    fig, ax = plt.subplots()
    plotting.plot_bars(ax, bars)
    assert [t.get_text() for t in ax.get_xticklabels()] == ["toy constant"]
    assert matplotlib.colors.same_color(ax.patches[0].get_facecolor()[:3], "C9")
    plt.close(fig)


def test_a_policy_kind_stores_only_its_own_policies(tmp_path, toy_method):
    assert isinstance(POLICY_KINDS["toy-constant"], PolicyKind)
    with pytest.raises(ValueError, match="cannot store a policy of type object"):
        write_record(tmp_path, {"job": "x"}, None, object())


def test_the_books_example_of_a_method_of_ones_own_runs_as_it_is_printed(tmp_path):
    page = (Path(__file__).resolve().parent.parent / "book" / "reproducibility.md").read_text()
    section = page[page.index("### A method of one's own") :]
    code = section.split("```python\n", 1)[1].split("```", 1)[0]
    try:
        exec(compile(code, "book/reproducibility.md", "exec"), {})
        record, _, stored = run_job(make_job("constant", 0, "smoke"), commit="test", out_dir=tmp_path)
        write_record(tmp_path, record, None, stored)
        assert read_record(tmp_path / f"{record['job']}.json")["policy"] == {
            "kind": "constant",
            "user": 0.25,
            "uav": -0.5,
        }
        assert label("constant") == "constant action" and "constant" in bar_order()
    finally:
        REGISTERED.pop("constant", None)
        POLICY_KINDS.pop("constant", None)
