"""The ``cobot`` command line."""

from __future__ import annotations

import sys
import types

import pytest

from server import cli


@pytest.fixture
def fake_uvicorn(monkeypatch):
    calls = []
    import uvicorn

    monkeypatch.setattr(uvicorn, "run", lambda app, **kwargs: calls.append((app, kwargs)))
    return calls


def test_help_lists_serve_and_bench(capsys):
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    assert "serve" in out and "bench" in out


def test_serve_runs_uvicorn_with_the_options_overriding_settings(monkeypatch, fake_uvicorn):
    monkeypatch.setenv("COBOT_PORT", "8111")
    assert cli.main(["serve", "--port", "8222"]) == 0
    (app, kwargs), = fake_uvicorn
    assert kwargs["host"] == "127.0.0.1" and kwargs["port"] == 8222
    assert app.state.settings.port == 8222


def test_serve_refuses_a_public_host_without_a_token(monkeypatch, capsys, fake_uvicorn):
    monkeypatch.delenv("COBOT_API_TOKEN", raising=False)
    assert cli.main(["serve", "--host", "0.0.0.0"]) != 0
    assert "COBOT_API_TOKEN" in capsys.readouterr().err
    assert fake_uvicorn == []


def test_serve_binds_a_public_host_when_a_token_is_set(monkeypatch, fake_uvicorn):
    monkeypatch.setenv("COBOT_API_TOKEN", "s3cret")
    assert cli.main(["serve", "--host", "0.0.0.0"]) == 0
    assert fake_uvicorn[0][1]["host"] == "0.0.0.0"


def test_serve_reports_an_unknown_scene_preset(monkeypatch, capsys, fake_uvicorn):
    monkeypatch.setenv("COBOT_SCENE_PRESET", "moon")
    assert cli.main(["serve"]) != 0
    assert "moon" in capsys.readouterr().err and fake_uvicorn == []


def test_unknown_options_are_an_error(capsys):
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["serve", "--bogus"])
    assert exit_info.value.code == 2 and "--bogus" in capsys.readouterr().err


@pytest.mark.parametrize("name", list(cli.BENCHMARKS))
def test_bench_hands_its_arguments_to_the_benchmark_module(monkeypatch, name):
    received = []
    fake = types.ModuleType(f"server.bench.{name}")
    fake.run = lambda argv: received.append(argv) or 7
    monkeypatch.setitem(sys.modules, f"server.bench.{name}", fake)
    assert cli.main(["bench", name, "--trials", "3", "--help"]) == 7
    assert received == [["--trials", "3", "--help"]]


def test_db_upgrade_then_current_reports_the_latest_revision(monkeypatch, tmp_path, capsys):
    from server.db.migrate import head_revision

    url = f"sqlite:///{tmp_path / 'cli.db'}"
    monkeypatch.setenv("COBOT_DATABASE_URL", url)
    assert cli.main(["db", "current"]) == 0
    assert "none (empty database)" in capsys.readouterr().out
    assert cli.main(["db", "upgrade"]) == 0
    out = capsys.readouterr().out
    assert f"current revision: {head_revision(url)}" in out


@pytest.mark.parametrize("host, loopback", [("127.0.0.1", True), ("localhost", True), ("::1", True),
                                            ("0.0.0.0", False), ("192.168.1.5", False),
                                            ("example.org", False)])
def test_is_loopback(host, loopback):
    assert cli.is_loopback(host) is loopback


def test_worker_trains_as_many_runs_at_once_as_configured(monkeypatch, tmp_path):
    """``--workers``, else ``COBOT_TRAINING_WORKERS`` (a container is configured by variables)."""
    import workers.consumer as consumer_module

    consumers = []

    class FakeConsumer:
        def __init__(self, queue, reap, workers: int = 1, embedded: bool = False,
                     reap_every_s: float = 15.0) -> None:
            consumers.append(workers)

        def run(self) -> None:
            pass

    monkeypatch.setattr(consumer_module, "TrainingConsumer", FakeConsumer)
    monkeypatch.setenv("COBOT_DATA_DIR", str(tmp_path))
    for name in ("COBOT_DATABASE_URL", "COBOT_REDIS_URL"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("COBOT_TRAINING_WORKERS", "3")
    assert cli.main(["worker"]) == 0
    assert cli.main(["worker", "--workers", "2"]) == 0
    assert consumers == [3, 2]
