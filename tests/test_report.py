"""Unit tests of ``mcs.reports.report`` (the tables and verdicts of chapters 9 and 10) and of the figure
functions of ``mcs.reports.plotting`` that those chapters call, on small synthetic records."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from scipy import stats  # noqa: E402

from mcs.experiments import ABLATIONS, BUDGETS, figure_jobs, load_report  # noqa: E402
from mcs.reports import plotting, report  # noqa: E402
from mcs.reports.table import interval_to_its_precision  # noqa: E402

PM = report.PM


def _record(method, mbit, seed=0, scenario=None, trainer=None, viol=0.01, curve=None, job=None, wall_s=10.0):
    evaluation = {
        "processed_mbit_mean": mbit,
        "processed_mbit_ci95": 2.0,
        "objective_mbit_mean": 2 * mbit,
        "violation_rate": viol,
    }
    curves = (
        {}
        if curve is None
        else {"processed_mbit": list(curve), "user_reward": list(curve), "uav_reward": [2 * v for v in curve]}
    )
    return {
        "method": method,
        "seed": seed,
        "scenario": scenario or {},
        "trainer": trainer or {},
        "evaluation": evaluation,
        "curves": curves,
        "job": job or f"{method}-{seed}",
        "budget": "paper",
        "wall_s": wall_s,
    }


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


# --------------------------------------------------------------------------- Table


def test_table_text_and_html_carry_the_same_cells():
    table = report.Table(("method", "value"), [("a <b>", "1.5"), ("c", "22.25")], title="T", notes=("n 3",))
    text = repr(table)
    assert text.splitlines()[0] == "T" and text.splitlines()[-1] == "n 3"
    assert "a <b>" in text and text.splitlines()[3].endswith(" 1.5")  # right-aligned number
    html = table._repr_html_()
    assert "a &lt;b&gt;" in html and '<td style="text-align: right">22.25</td>' in html
    assert html.count("<tr>") == 3  # the header and two rows


def test_table_wraps_and_splits_to_fit_the_width():
    wide = report.Table(("claim", "x"), [("word " * 30, "1")], width=40)
    assert max(len(line) for line in wide.text().splitlines()) <= 40
    assert "word" in wide.text().splitlines()[3]
    many = report.Table(
        ["name"] + [f"column {i}" for i in range(12)],
        [["row"] + [f"{i}.{i}{i}" for i in range(12)]],
        width=50,
    )
    lines = many.text().splitlines()
    assert max(len(line) for line in lines) <= 50
    assert sum(line.startswith("name") for line in lines) >= 2  # column blocks repeat the first column
    assert all(f"{i}.{i}{i}" in many.text() for i in range(12))


def test_table_rejects_bad_input():
    with pytest.raises(ValueError, match="Table.rows"):
        report.Table(("a", "b"), [("1",)])
    with pytest.raises(ValueError, match="Table.align"):
        report.Table(("a", "b"), [("1", "2")], align="lx")
    with pytest.raises(ValueError, match="Table.columns"):
        report.Table((), [])
    with pytest.raises(ValueError, match="Table.width"):
        report.Table(("a",), [], width=5)


def test_interval_helpers():
    assert report.interval(1.234, 0.5) == f"1.2 {PM} 0.5"
    assert report.interval(1.0, 0.01234, digits=3) == f"1.000 {PM} 0.012"
    half = stats.t.ppf(0.975, 2) * 1.0 / np.sqrt(3)  # samples 1, 2, 3: s = 1
    assert report.mean_interval([1.0, 2.0, 3.0], digits=2) == f"2.00 {PM} {half:.2f}"
    assert report.mean_interval([]) == report.NOT_MEASURED
    with pytest.raises(ValueError, match="digits"):
        report.interval(1.0, 1.0, digits=-1)


@pytest.mark.parametrize(
    "mean, half, shown",
    [
        (950.2, 35.2, "950 ± 40"),
        (1549.8, 136.2, "1550 ± 140"),
        (-43.2, 21.9, "-40 ± 20"),
        (403.4, 15.7, "403 ± 16"),
        (0.5, 0.0123, "0.500 ± 0.012"),
        (0.5, 0.0456, "0.50 ± 0.05"),
        (3.0, 0.0, "3 ± 0"),
        (1.04, float("nan"), "1.0 ± nan"),
        (2.4e4, 340.0, "24000 ± 300"),
    ],
)
def test_an_interval_to_its_precision(mean, half, shown):
    assert interval_to_its_precision(mean, half) == shown.replace("±", PM)


# --------------------------------------------------------------------------- chapter 9


def test_curve_statistics_and_convergence():
    curve = np.concatenate([np.full(800, 10.0), np.full(200, 11.0)])
    rec = _record("ckan-happo", 1.0, curve=curve)
    assert report.start_mean(rec, "processed_mbit") == 10.0
    assert report.final_mean(rec, "processed_mbit") == 11.0  # last 10% = last 100 episodes
    assert report.final_mean(rec, "processed_mbit", fraction=0.3) == pytest.approx(
        (100 * 10 + 200 * 11) / 300
    )
    # last 200 episodes (11) against the 200 before the last 20% (10): +10%
    assert report.run_convergence(rec) == pytest.approx(0.1)
    assert report.run_convergence(_record("ckan-happo", 1.0, curve=np.ones(100))) is None
    with pytest.raises(ValueError, match="fraction"):
        report.final_mean(rec, "processed_mbit", fraction=0.0)
    with pytest.raises(ValueError, match="window"):
        report.start_mean(rec, "processed_mbit", window=0)
    table = report.convergence_table(
        {
            "flat": [_record("ckan-happo", 1.0, seed=s, curve=np.ones(1000)) for s in (0, 1)],
            "rising": [rec],
            "none": [],
        }
    )
    assert table.rows[0] == ("flat", "0: +0.0%, 1: +0.0%", "True")
    assert table.rows[1] == ("rising", "0: +10.0%", "False")
    assert table.rows[2][1] == report.NOT_MEASURED


def test_live_run_summary():
    # the last 128 of 640 episodes rise by 4%: the last 200 average 102.56 against 100 before the tail
    curve = np.concatenate([np.full(512, 100.0), np.full(128, 104.0)])
    text = report.live_run_summary(curve, 20)
    assert "first iteration 100,\n  last iteration 100\n" in text  # rounded to 10 Mbit
    assert max(len(line) for line in text.splitlines()) <= 88
    assert "change +3%" in text and "converged (|change| < 2%): False" in text
    with pytest.raises(ValueError, match="iterations"):
        report.live_run_summary(curve, 7)


def test_reward_table_by_hand():
    runs = {
        m: [_record(m, 1.0, seed=s, curve=np.full(1000, base + s)) for s in range(3)]
        for m, base in (("ckan-happo", 20.0), ("cnn-happo", 10.0), ("mlp-happo", 10.0))
    }
    table = report.reward_table(runs)
    half = stats.t.ppf(0.975, 2) / np.sqrt(3)  # seeds base + 0, 1, 2: s = 1
    assert table.rows[0] == (
        "CKAN-HAPPO",
        "3",
        f"21.0 {PM} {half:.1f}",
        f"21.0 {PM} {half:.1f}",
        f"42.0 {PM} {2 * half:.1f}",
        f"42.0 {PM} {2 * half:.1f}",
    )


def test_study_groups_samples_and_evaluation_table():
    records = [_record("ckan-happo", 10.0 + s, seed=s) for s in range(3)]
    records += [_record("ckan-happo", 5.0, seed=s, trainer=ABLATIONS["shared-critic"]) for s in range(2)]
    groups = report.study_groups(
        records,
        [
            ("default", "ckan-happo", None),
            ("shared", "ckan-happo", ABLATIONS["shared-critic"]),
            ("control", "cnnmatched-happo", None),
        ],
    )
    assert [len(g) for g in groups.values()] == [3, 2, 0]
    table = report.evaluation_table(groups, title="t")
    half = stats.t.ppf(0.975, 2) / np.sqrt(3)
    assert table.rows[0] == ("default", "0, 1, 2", f"11.0 {PM} {half:.1f}", f"0.010 {PM} 0.000")
    assert table.rows[1][2] == f"5.0 {PM} 0.0" and table.rows[2][1] == report.NOT_MEASURED
    seeds = report.seed_table({"ckan-happo": groups["default"]})
    assert seeds.rows[1] == ("CKAN-HAPPO", "1", f"11.0 {PM} 2.0", "0.010")
    spread = report.seed_spread_table({"ckan-happo": groups["default"], "cnn-happo": groups["control"]})
    assert spread.rows == [("CKAN-HAPPO", "1.0", "2.0"), ("CNN-HAPPO", report.NOT_MEASURED, "")]


def test_job_status_and_cost_tables():
    jobs = figure_jobs("ablations", "smoke")
    done = [j for j in jobs if j.seed == 0]
    records = [dict(_record(j.method, 1.0, job=j.name), wall_s=36.0) for j in done]
    table = report.job_status_table("studies", jobs, records)
    assert table.title == f"studies: {len(done)} of {len(jobs)} runs committed"
    trainers = [row[1] for row in table.rows]
    # the studies, then the default-trainer rows: the matched MLP head, the mixed policies and their sources
    assert trainers[: len(ABLATIONS)] == list(ABLATIONS) and set(trainers[len(ABLATIONS) :]) == {"default"}
    assert (
        report.trainer_label({"critic": "shared"}) == "shared-critic"
        and report.trainer_label(None) == "default"
    )
    cost = report.cost_table(records, workers=2)
    assert cost.rows[-1] == ("all", str(len(done)), f"{len(done) * 36 / 3600:.2f}", "")
    assert cost.notes == (f"shared between 2 workers that are never idle: {len(done) * 18 / 3600:.2f} hours",)


def test_sb3_tuning_table():
    tuning = {
        "episodes": 4,
        "seed": 0,
        "best": "b",
        "rows": [
            {
                "name": "a",
                "diverged": False,
                "processed_mbit": 1.25,
                "processed_mbit_ci95": 0.5,
                "violation_rate": 0.1,
            },
            {"name": "b", "diverged": True},
        ],
    }
    table = report.sb3_tuning_table(tuning)
    assert table.rows == [("a", f"1.2 {PM} 0.5", "0.100"), ("b", "diverged (NaN policy)", "")]
    assert table.notes == ("best: b",)
    assert table.title.endswith(f"mean action on {BUDGETS['paper'].eval_episodes} validation episodes")
    assert report.sb3_tuning_table({**tuning, "eval_episodes": 16}).title.endswith(
        "on 16 validation episodes"
    )


def test_load_report_reads_a_committed_report_and_refuses_other_names():
    assert load_report("sb3_tuning.json")["best"]
    with pytest.raises(ValueError, match="name"):
        load_report("no_such_report.json")


def test_budget_and_scenario_summaries():
    assert report.budget_summary([{}] * 3, "smoke").startswith("3 result records of the 'smoke' budget")
    assert "U in (2, 5)" in report.scenario_summary([{}], "smoke")
    assert report.scenario_summary([{}], "smoke").startswith("1 result records")
    for bad in (report.budget_summary, report.scenario_summary):
        with pytest.raises(ValueError, match="budget"):
            bad([], "huge")
    assert report.by_label({"cnn-happo": [1]}) == {"CNN-HAPPO": [1]}


# --------------------------------------------------------------------------- chapter 10


def _sweep_records():
    """Fig. 5 at U = 1, 2, 5 (the default) and 6 for two methods: "a" rises concavely, "b" is flat."""
    records = []
    for u, level in ((1, 100.0), (2, 200.0), (5, 260.0), (6, 270.0)):
        scenario = {} if u == 5 else {"num_uavs": u}
        for s, noise in enumerate((-1.0, 0.0, 1.0)):
            records.append(_record("ckan-happo", level + noise, seed=s, scenario=scenario))
            records.append(_record("heuristic", 150.0 + noise, seed=s, scenario=scenario))
    return records


def test_sweep_points_and_labels():
    assert report.sweep_point("num_uavs", 5) == {} and report.sweep_point("num_uavs", 2) == {"num_uavs": 2}
    assert report.point_label("num_uavs", 2) == "U=2" and report.point_label("uav_cpu_hz", 4e9) == "4 GHz"
    with pytest.raises(ValueError, match="parameter"):
        report.point_label("bandwidth_hz", 1)
    with pytest.raises(ValueError, match="parameter"):
        report.sweep_point("no_such_field", 1)


def test_coverage_sweep_and_method_tables():
    jobs = figure_jobs("5", "smoke")  # U in (2, 5), one seed
    records = [
        _record(j.method, 100.0, scenario=dict(j.scenario), job=j.name)
        for j in jobs
        if j.method == "heuristic"
    ]
    table = report.coverage_table(records, "5", "smoke")
    assert table.columns == ("method", "U=2", "U=5")
    assert table.rows[4] == ("heuristic", "1/1", "1/1") and table.rows[0] == ("CKAN-HAPPO", "0/1", "0/1")
    assert table.notes == (f"2 of {len(jobs)} planned runs committed",)
    with pytest.raises(ValueError, match="figure"):
        report.coverage_table(records, "3", "smoke")
    data = plotting.point_stats(_sweep_records(), "num_uavs", 5)
    sweep = report.sweep_table(data, "num_uavs")
    half = stats.t.ppf(0.975, 2) / np.sqrt(3)
    assert sweep.columns == ("method", "U=1", "U=2", "U=5", "U=6")
    assert sweep.rows[0][1] == f"100 {PM} {half:.0f} (3)" and sweep.rows[1][1] == report.NOT_MEASURED
    objective = report.sweep_table(
        plotting.point_stats(_sweep_records(), "num_uavs", 5, "objective_mbit_mean"),
        "num_uavs",
        what="the paper's objective",
    )
    assert (
        objective.title.startswith("the paper's objective")
        and objective.rows[0][1] == f"200 {PM} {2 * half:.0f} (3)"
    )
    default = [r for r in _sweep_records() if not r["scenario"]]
    summary = report.method_table(default)
    assert summary.rows[0] == (
        "CKAN-HAPPO",
        "3",
        f"260.0 {PM} {half:.1f}",
        f"520.0 {PM} {2 * half:.1f}",
        f"0.010 {PM} 0.000",
    )
    assert summary.rows[-1][2] == report.NOT_MEASURED


# --------------------------------------------------------------------------- the figure functions


def test_plot_live_run_draws_the_episodes_and_iteration_means():
    curve = np.arange(64, dtype=float)
    fig, ax = plt.subplots()
    means = plotting.plot_live_run(ax, curve, 4)
    np.testing.assert_allclose(means, [7.5, 23.5, 39.5, 55.5])
    episodes, per_iteration = ax.get_lines()
    np.testing.assert_array_equal(episodes.get_ydata(), curve)
    np.testing.assert_array_equal(per_iteration.get_xdata(), [16, 32, 48, 64])
    assert len(ax.patches) == 1  # the shaded tail
    with pytest.raises(ValueError, match="iterations"):
        plotting.plot_live_run(ax, curve, 5)
    with pytest.raises(ValueError, match="tail"):
        plotting.plot_live_run(ax, curve, 4, tail=1.5)


def test_plot_reward_panel_and_processed_curves():
    records = [
        _record(m, 1.0, seed=s, curve=np.full(300, 1.0 + s))
        for m in ("ckan-happo", "mlp-happo")
        for s in range(2)
    ]
    fig, ax = plt.subplots()
    data = plotting.plot_reward_panel(ax, records, "uav_reward", "title", window=10)
    assert set(data) == {"ckan-happo", "mlp-happo"} and len(ax.get_lines()) == 2
    np.testing.assert_allclose(ax.get_lines()[0].get_ydata(), 3.0)  # mean of 2 * (1, 2)
    assert ax.get_title() == "title"
    fig, ax = plt.subplots()
    assert (
        plotting.plot_reward_panel(ax, [], "user_reward") == {}
        and "not yet measured" in ax.texts[0].get_text()
    )
    with pytest.raises(ValueError, match="key"):
        plotting.plot_reward_panel(ax, records, "processed_mbit")
    fig, ax = plt.subplots()
    data = plotting.plot_processed_curves(ax, records, window=10)
    assert len(ax.get_lines()) == 2 and data["ckan-happo"][3] == 2
    np.testing.assert_allclose(ax.get_lines()[1].get_ydata(), 1.5)


def test_bars_from_records():
    records = [_record("random", v, seed=s) for s, v in enumerate((4.0, 6.0))]
    records += [_record("ckan-happo", v, seed=s) for s, v in enumerate((1.0, 3.0))]
    bars = plotting.record_bars(records)
    assert bars[0][:2] == ("ckan-happo", 2.0) and bars[0][2] == pytest.approx(stats.t.ppf(0.975, 1))
    assert bars[1][:2] == ("random", 5.0)
    assert plotting.record_bars(records, metric="objective_mbit_mean")[1][:2] == ("random", 10.0)
    fig, ax = plt.subplots()
    plotting.plot_bars(ax, bars, "t", ylabel="y")
    assert [p.get_height() for p in ax.patches] == [2.0, 5.0] and ax.get_ylabel() == "y"
    assert [t.get_text() for t in ax.get_xticklabels()] == ["CKAN-HAPPO", "random"]
    fig, ax = plt.subplots()
    plotting.plot_bars(ax, [], "empty")
    assert not ax.patches and "no committed run" in ax.texts[0].get_text()


def test_plot_sweep_draws_one_errorbar_per_method_at_every_planned_tick():
    fig, ax = plt.subplots()
    data = plotting.plot_sweep(ax, _sweep_records(), "num_uavs", (1, 2, 3, 4, 5, 6), xlabel="U", title="t")
    assert set(data) == {"ckan-happo", "heuristic"}
    assert len(ax.containers) == 2  # one errorbar per method
    np.testing.assert_allclose(ax.containers[0].lines[0].get_ydata(), [100.0, 200.0, 260.0, 270.0])
    np.testing.assert_array_equal(ax.get_xticks(), [1, 2, 3, 4, 5, 6])
    fig, ax = plt.subplots()
    assert plotting.plot_sweep(ax, [], "uav_cpu_hz", (2e9, 4e9), xscale=1e-9) == {}
    np.testing.assert_allclose(ax.get_xticks(), [2.0, 4.0])
    with pytest.raises(ValueError, match="values"):
        plotting.plot_sweep(ax, [], "num_uavs", ())
    fig, ax = plt.subplots()
    data = plotting.plot_sweep(ax, _sweep_records(), "num_uavs", (1, 2, 5, 6), metric="objective_mbit_mean")
    np.testing.assert_allclose(data["ckan-happo"][1], [200.0, 400.0, 520.0, 540.0])
    assert ax.get_ylabel() == plotting.METRIC_AXES["objective_mbit_mean"]
    with pytest.raises(ValueError, match="metric"):
        plotting.plot_processed_vs(ax, _sweep_records(), "num_uavs", 5, metric="reward")


def test_docstring_is_refilled_to_the_page_width():
    class Documented:
        """First paragraph, a long one: every word of it must survive the refill, and no line of the
        result may be wider than the width asked for, however long the source lines were.

        Second paragraph."""

    text = report.docstring(Documented, width=40)
    paragraphs = text.split("\n\n")
    assert len(paragraphs) == 2 and paragraphs[1] == "Second paragraph."
    assert max(len(line) for line in text.splitlines()) <= 40
    assert paragraphs[0].split() == Documented.__doc__.split("\n\n")[0].split()
    with pytest.raises(ValueError, match="width"):
        report.docstring(Documented, width=5)
    with pytest.raises(ValueError, match="no docstring"):
        report.docstring(type("Bare", (), {}))


def test_curve_runs_keeps_the_default_runs_that_have_curves():
    records = [
        _record("ckan-happo", 1.0, seed=1, curve=np.ones(10)),
        _record("ckan-happo", 1.0, seed=0, curve=np.ones(10)),
        _record("ckan-happo", 1.0, seed=2),  # no curve
        _record("ckan-happo", 1.0, seed=3, curve=np.ones(10), scenario={"num_uavs": 2}),
        _record("cnn-happo", 1.0, seed=0, curve=np.ones(10), trainer={"critic": "shared"}),
    ]
    runs = report.curve_runs(records, ("ckan-happo", "cnn-happo"))
    assert [r["seed"] for r in runs["ckan-happo"]] == [0, 1] and runs["cnn-happo"] == []
    assert list(report.by_label(runs)) == ["CKAN-HAPPO", "CNN-HAPPO"]


def test_violation_type_table_in_percent_per_constraint():
    runs = []
    for seed, rate in ((0, 0.01), (1, 0.03)):
        record = _record("heuristic", 1.0, seed=seed)
        record["evaluation"].update({f"violation_rate_{c}": rate for c in report.USER_SLOT + report.UAV_SLOT})
        record["evaluation"]["violation_rate_uav_idle_cpu"] = 0.5
        runs.append(record)
    table = report.violation_type_table(runs, ("heuristic", "random"))
    assert table.rows == [("heuristic", "2", "2.00", "2.00", "2.00", "2.00", "2.00", "50.00")]


def test_network_table_divides_by_each_runs_users_and_marks_missing_networks():
    large = {"num_users": 100, "num_uavs": 20, "area_x_m": 2000.0, "area_y_m": 2000.0}
    records = []
    for s, noise in enumerate((-1.0, 0.0, 1.0)):
        for scenario, mbit in ((None, 200.0), (large, 1000.0)):
            record = _record("heuristic", mbit + noise, seed=s, scenario=scenario)
            records.append({**record, "config": {"num_users": (scenario or {}).get("num_users", 20)}})
    table = report.network_table(records, ("ckan-happo", "heuristic"), {"K=20": None, "K=100": large})
    half = stats.t.ppf(0.975, 2) / np.sqrt(3)
    assert table.columns[:3] == ("method", "network", "seeds")
    assert table.rows[0] == ("CKAN-HAPPO", "K=20", "0", report.NOT_MEASURED, "", "")
    assert table.rows[2] == (
        "heuristic",
        "K=20",
        "3",
        f"10.0 {PM} {half / 20:.1f}",
        f"20.0 {PM} {half / 10:.1f}",
        f"0.010 {PM} 0.000",
    )
    assert table.rows[3][3] == f"10.0 {PM} {half / 100:.1f}" and table.rows[3][2] == "3"


def test_study_cost_table_from_a_benchmark_and_the_records():
    large = {"num_users": 100, "num_uavs": 20, "compact_state": True}
    bench = {
        "settings": {"large": large, "job_iterations": 250},
        "rows": [
            {"method": m, "scenario": "paper", "iteration_s": 2.0, "update_s": 1.6, "critic_s": 0.4}
            for m in ("ckan-happo", "mlp-happo")
        ]
        + [
            {"method": m, "scenario": "large", "iteration_s": 36.0, "update_s": 34.0, "critic_s": 22.1}
            for m in ("ckan-happo", "mlp-happo")
        ]
        + [
            {"method": m, "scenario": "large-compact", "iteration_s": 14.4, "update_s": 12.5, "critic_s": 1.0}
            for m in ("ckan-happo", "mlp-happo")
        ],
    }
    records = [
        _record("heuristic", 1.0, seed=s, scenario=large, wall_s=w) for s, w in ((0, 3000.0), (1, 4200.0))
    ]
    records += [
        _record("mlp-happo", 1.0, seed=0, scenario=large, wall_s=5400.0),
        _record("heuristic", 1.0, seed=2, scenario={"num_users": 100, "num_uavs": 20}, wall_s=9e9),
    ]
    methods = ("ckan-happo", "mlp-happo", "heuristic", "random")
    table = report.study_cost_table(bench, records, methods, seeds=5, scenario=large)
    assert table.rows[0] == (
        "CKAN-HAPPO",
        "250 iterations of 14.4 s",
        "1.00",
        "5.0",
        "2.50",
        "18.0",
        "25% / 65% / 8%",
    )
    assert table.rows[1] == (
        "MLP-HAPPO",
        "mean wall time of 1 committed job(s)",
        "1.50",
        "7.5",
        "2.50",
        "18.0",
        "25% / 65% / 8%",
    )
    assert table.rows[2] == ("heuristic", "mean wall time of 2 committed job(s)", "1.00", "5.0", "", "", "")
    assert table.rows[3] == ("random", report.NOT_MEASURED, "", "", "", "", "")
    assert table.rows[4] == ("all", "", "", "17.5", "", "", "")


def test_network_groups_names_every_method_at_every_point():
    small, large = {"compact_state": True}, {"num_users": 100, "compact_state": True}
    records = [
        _record("ckan-happo", 1.0, seed=s, scenario=point) for s in range(2) for point in (small, large)
    ]
    records.append(_record("ckan-happo", 1.0, seed=0))  # the paper's state: in no group
    groups = report.network_groups(records, ("ckan-happo", "mlp-happo"), {"K=20": small, "K=100": large})
    assert list(groups) == ["CKAN-HAPPO, K=20", "CKAN-HAPPO, K=100", "MLP-HAPPO, K=20", "MLP-HAPPO, K=100"]
    assert [len(runs) for runs in groups.values()] == [2, 2, 0, 0]
    assert all(r["scenario"] == large for r in groups["CKAN-HAPPO, K=100"])
