import json
from pathlib import Path

import pytest

from benchmarks import cli, suites
from benchmarks.runner import Task, execute, run_tasks
from benchmarks.schema import validate

TIMING = ("fit_seconds", "us_per_sample", "seconds")


def strip_timing(metrics):
    if isinstance(metrics, dict):
        return {k: strip_timing(v) for k, v in metrics.items() if k not in TIMING}
    return metrics


@pytest.mark.parametrize("suite", ["quick", "units", "speed", "peers", "thesis", "rl", "robot"])
@pytest.mark.slow
def test_every_suite_runs_reduced_and_validates(tmp_path, suite):
    if suite == "rl":
        pytest.importorskip("stable_baselines3")
    if suite == "robot":
        pytest.importorskip("mujoco")
        pytest.importorskip("pinocchio")
    if suite == "peers":
        pytest.importorskip("sysidentpy")
        pytest.importorskip("pysindy")
        pytest.importorskip("padasip")
    tasks = suites.build(suite, "reduced")
    if suite == "thesis":  # the cheap experiments; the others run in the benchmark
        tasks = [t for t in tasks if t.name in ("impedance", "table1", "p_controlled_pendulum")]
    assert tasks
    records = run_tasks(tasks, progress=False)
    assert [r["name"] for r in records] == [t.name for t in tasks]
    assert all(r["status"] == "ok" for r in records), [r["error"] for r in records if r["error"]]
    doc = {
        "schema_version": 1,
        "created": "now",
        "command": [],
        "records": json.loads(json.dumps(records, default=str)),
    }
    validate(doc)
    if suite == "rl":  # the table of both agents on the same starts, and the figure
        from benchmarks.report import markdown
        from benchmarks.rl import figure

        text = markdown(records)
        assert "| seed | trained on the plant |" in text and "within 10 % on" in text
        run = records[0]["metrics"]
        assert run["on_model"]["starts"] == run["on_plant"]["starts"]
        assert figure([run], tmp_path / "rl.png").stat().st_size > 10_000


def test_data_suite_reduced(tmp_path, monkeypatch):
    data = Path("../shared/data")
    if not (data / "CascadedTanks" / "dataBenchmark.mat").is_file():
        pytest.skip("measured data not present at ../shared/data")
    monkeypatch.setenv("HONU_DATA", str(data))
    (rec,) = run_tasks(suites.build("data", "reduced"), progress=False)
    assert rec["status"] == "ok", rec["error"]
    score = rec["metrics"]["scores"][0]
    assert score["unit"] == "V" and score["rmse"] > 0


def test_cli_writes_json_markdown_and_figures(tmp_path):
    code = cli.main(["speed", "--size", "reduced", "--out", str(tmp_path), "--no-progress"])
    assert code == 0
    doc = json.loads((tmp_path / "results.json").read_text())
    validate(doc)
    assert {r["name"] for r in doc["records"]} >= {"fit time vs samples", "free run vs horizon"}
    assert "## speed" in (tmp_path / "results.md").read_text()
    assert list((tmp_path / "figures").glob("speed_*.png"))
    assert not (tmp_path / "results.partial.jsonl").exists()


def test_a_failing_run_is_recorded_not_raised():
    rec = execute(
        Task(
            "units",
            "bad",
            "benchmarks.scoring:score_unit",
            {"unit": "XNU", "learner": "LM", "mode": "static", "plant": "pendulum"},
        )
    )
    assert rec["status"] == "error" and "unit must be one of" in rec["error"]


@pytest.mark.slow
def test_dask_backend_gives_the_same_records_as_local():
    distributed = pytest.importorskip("distributed")
    tasks = suites.build("quick", "reduced")[:3]
    local = run_tasks(tasks, progress=False)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        # the address, as `honu-bench --backend dask --scheduler ADDRESS` passes it
        remote = run_tasks(
            tasks, backend="dask", scheduler=cluster.scheduler_address, progress=False
        )
    assert [r["name"] for r in remote] == [r["name"] for r in local]
    for a, b in zip(local, remote, strict=True):
        assert strip_timing(a["metrics"]) == strip_timing(b["metrics"])


def test_joblib_backend_gives_the_same_records_as_serial():
    tasks = suites.build("quick", "reduced")[:2]
    a = run_tasks(tasks, progress=False)
    b = run_tasks(tasks, backend="joblib", n_jobs=2, progress=False)
    assert [strip_timing(r["metrics"]) for r in a] == [strip_timing(r["metrics"]) for r in b]


def test_schema_rejects_broken_documents():
    with pytest.raises(ValueError, match="schema_version must be 1"):
        validate({"schema_version": 2, "records": []})
    with pytest.raises(ValueError, match=r"records\[0\] lacks 'metrics'"):
        validate(
            {"schema_version": 1, "records": [{"suite": "x", "name": "y", "params": {}, "seed": 0}]}
        )


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="suite must be one of"):
        suites.build("everything")
    with pytest.raises(ValueError, match="backend must be one of"):
        run_tasks([], backend="mpi")


def test_the_dask_backend_starts_a_local_cluster_without_a_scheduler():
    pytest.importorskip("distributed")
    tasks = suites.build("quick", "reduced")[:1]
    (rec,) = run_tasks(tasks, backend="dask", progress=False)
    assert rec["status"] == "ok"


def test_the_cli_describes_its_suites_and_refuses_an_empty_run(tmp_path, capsys, monkeypatch):
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    text = capsys.readouterr().out
    for suite in suites.SUITES:
        assert f"  {suite} " in text
    assert "default: honu-bench-results" in text and "reduced:" in text
    monkeypatch.setenv("HONU_DATA", str(tmp_path / "none"))
    assert cli.main(["data", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "honu-bench data --download" in err and "--data-dir DIR" in err
    assert "nothing ran (skipped: data)" in err


def test_a_list_of_suites_runs_those_it_can_and_names_the_skipped(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("HONU_DATA", str(tmp_path / "none"))
    argv = ["speed", "data", "--size", "reduced", "--out", str(tmp_path), "--no-progress"]
    assert cli.main(argv) == 0
    captured = capsys.readouterr()
    assert "skipping the data suite" in captured.err and "skipped: data" in captured.out
    doc = json.loads((tmp_path / "results.json").read_text())
    assert {r["suite"] for r in doc["records"]} == {"speed"}


def test_thesis_experiments_draw_their_figures(tmp_path):
    pytest.importorskip("matplotlib")
    tasks = [t for t in suites.build("thesis", "reduced", str(tmp_path)) if t.name == "impedance"]
    (rec,) = run_tasks(tasks, progress=False)
    assert rec["status"] == "ok" and rec["metrics"]["thesis"] == "fig 25-27"
    assert (tmp_path / "thesis_fig25-27_impedance.png").stat().st_size > 1000


def test_results_json_gets_the_usual_permissions(tmp_path):
    import os

    from benchmarks.report import write_json

    mask = os.umask(0)
    os.umask(mask)
    path = write_json(tmp_path, [], ["honu-bench", "quick"])
    assert path.stat().st_mode & 0o777 == 0o666 & ~mask
