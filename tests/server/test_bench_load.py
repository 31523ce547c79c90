"""``cobot bench load`` end to end against a real ``cobot serve`` (a few viewers, a short run)."""

import json

import pytest

from server.bench import load as bench_load


@pytest.mark.timeout(180)
def test_the_load_benchmark_reports_every_request_every_viewer_and_the_servers_memory(tmp_path, capsys):
    out = tmp_path / "load.json"
    status = bench_load.run(["--viewers", "2", "--rate", "10", "--seconds", "4", "--json", str(out)])
    results = json.loads(out.read_text())
    assert status == 0 and results["errors"] == 0, results["error_samples"]
    # open loop: one request every 1/rate s, all answered
    assert results["requests_sent"] == 40 and results["requests_answered"] == 40
    assert (0 < results["api_latency_ms"]["median"] <= results["api_latency_ms"]["p99"]
            <= results["api_latency_ms"]["max"])
    assert results["viewer_fps"]["min"] > 1.0  # both viewers received a stream of frames
    memory = results["server_rss_mib"]
    assert 50 < memory["start"] <= memory["peak"] and memory["end"] <= memory["peak"]
    assert "answered, 0 errors" in capsys.readouterr().out


def test_bad_arguments_are_refused_with_a_message(capsys):
    with pytest.raises(SystemExit):
        bench_load.run(["--rate", "0"])
    assert "--rate > 0" in capsys.readouterr().err
