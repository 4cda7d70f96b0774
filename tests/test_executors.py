"""The stage graph on another executor (issue 13): a Dask LocalCluster gives the local run's summary bit for bit,
and a run on one resumes on the other."""

from __future__ import annotations

import json

import pytest

from hsiloop.study import pipeline as pipeline_module
from hsiloop.study import run_studies

from .test_reliability import _study

distributed = pytest.importorskip("distributed")


def _comparable(summary) -> dict:
    summary = summary.to_json()
    for key in ("total_run_time_s", "phase_times_s", "workers"):
        summary.pop(key)
    for s in summary["studies"].values():
        s.pop("run_times_s")
    return summary


def test_a_dask_cluster_gives_the_local_summary_bit_for_bit_and_resumes_locally(tmp_path, monkeypatch):
    study = _study(tmp_path)
    local = run_studies([study], tmp_path / "local", progress=False, workers=2)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        on_dask = run_studies([study], tmp_path / "dask", progress=False, scheduler=cluster.scheduler_address)
    assert on_dask.workers == 2  # the cluster's threads
    assert _comparable(on_dask) == _comparable(local)
    # The Dask run's checkpoints resume here, every stage from its file.
    monkeypatch.setattr(pipeline_module, "_run_stage", lambda *a: pytest.fail("a stage ran again"))
    resumed = run_studies([study], tmp_path / "dask", progress=False, workers=1, resume=True)
    assert _comparable(resumed) == _comparable(local)


def test_an_unreachable_scheduler_is_one_clear_error(tmp_path):
    from hsiloop.errors import HsiloopError

    with pytest.raises(HsiloopError, match="--scheduler tcp://127.0.0.1:9: cannot connect"):
        run_studies([_study(tmp_path)], tmp_path / "out", progress=False, scheduler="tcp://127.0.0.1:9")
    assert not (tmp_path / "out").exists()  # nothing written


def test_several_studies_run_as_one_graph_from_the_command_line(tmp_path):
    from hsiloop.cli import main

    a = _study(tmp_path, name="a.toml")
    b = _study(tmp_path, name="b.toml")
    b.write_text(b.read_text().replace('name = "tiny"', 'name = "tiny B"').replace("seed = 3", "seed = 4"))
    out = tmp_path / "both"
    assert main(["run", str(a), str(b), "--out", str(out), "--quiet", "--workers", "2"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["studies"]) == {"tiny", "tiny B"}
    assert (out / "tiny" / "posteriors").is_dir() and (out / "tiny_B" / "posteriors").is_dir()
