"""``cobot bench train`` and ``cobot bench inference`` run end to end (tiny sizes)."""

import json

from server.bench import inference as bench_inference
from server.bench import train as bench_train
from server.cli import BENCHMARKS


def test_the_learning_benchmarks_are_registered():
    assert {"train", "inference"} <= set(BENCHMARKS)


def test_bench_train_reports_time_share_and_metrics(tmp_path, capsys):
    out = tmp_path / "train.json"
    assert bench_train.run(["--runs", "1", "--iterations", "3", "--batch-size", "8", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    run = data["runs"][0]
    assert run["timings"]["iterations"] == 3 and 0 < run["timings"]["data_share"] < 1
    assert "q_accuracy" in run["metrics"] and run["placement_check"]["placements"] == 20
    assert run["usable_after"] is None  # three iterations find nothing
    assert data["median"]["total_s"] == run["timings"]["total_s"]
    assert "median:" in capsys.readouterr().out


def test_bench_inference_reports_both_layouts(tmp_path, capsys):
    out = tmp_path / "inference.json"
    assert bench_inference.run(["--frames", "3", "--warmup", "1", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    for layout in ("channels_last", "contiguous"):
        assert data[layout]["forward"]["frames"] == 3 and data[layout]["heat_map"]["median_ms"] > 0
    assert "channels_last" in capsys.readouterr().out


def test_bench_camera_measures_the_stream_idle_and_during_training(tmp_path, capsys):
    from server.bench import camera as bench_camera

    out = tmp_path / "camera.json"
    assert bench_camera.run(["--seconds", "1.5", "--windows", "1", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    for phase in ("idle", "training"):
        window = data[phase][0]
        assert 0 < window["fps"] <= data["camera_fps_setting"] * 1.2 and window["state_requests"] > 5
    assert data["training"][0]["iteration"] > 0  # measured while the run trained
    assert "during" not in capsys.readouterr().err
