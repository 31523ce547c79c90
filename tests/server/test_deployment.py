"""docker-compose.yml and the Dockerfile hold up against the real code: Docker does not run here,
so every command, setting and route they name is checked with the CLI's parser, the settings and
the application themselves."""

from __future__ import annotations

import json
import os
import re
import shlex
import tomllib
import warnings
from pathlib import Path

import pytest
import yaml

from server import cli
from server.core.config import Settings
from server.main import create_app

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message="Using `httpx` with `starlette.testclient`")
    from fastapi.testclient import TestClient

ROOT = Path(__file__).resolve().parents[2]
COBOT_SERVICES = {"server": "serve", "worker": "worker"}
"""The compose services that run the cobot image, and the ``cobot`` command each runs."""
TOKEN = "a-token-for-the-test"


def _dockerfile() -> dict[str, list[str]]:
    """Instruction -> the argument strings of each occurrence (continuations joined)."""
    instructions: dict[str, list[str]] = {}
    text = re.sub(r"\\\n", " ", (ROOT / "Dockerfile").read_text())
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            name, _, arguments = line.partition(" ")
            instructions.setdefault(name.upper(), []).append(arguments.strip())
    return instructions


DOCKERFILE = _dockerfile()
COMPOSE = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
SERVICES = COMPOSE["services"]


def _exec_form(instruction: str) -> list[str]:
    """The last ENTRYPOINT or CMD, which must be in exec (JSON) form: no shell in between."""
    return json.loads(DOCKERFILE[instruction][-1])


def _image_environment() -> dict[str, str]:
    env: dict[str, str] = {}
    for arguments in DOCKERFILE.get("ENV", []):
        for assignment in shlex.split(arguments):
            name, _, value = assignment.partition("=")
            env[name] = value
    return env


def _interpolate(value: str) -> str:
    """Compose's ``${VAR}``, ``${VAR:-default}`` and ``${VAR:?error}`` as on a host that sets
    only COBOT_API_TOKEN."""
    def substitute(match: re.Match) -> str:
        name, operator, word = match.group(1), match.group(2) or "", match.group(3) or ""
        if name == "COBOT_API_TOKEN":
            return TOKEN
        if operator in (":-", "-"):
            return word
        raise AssertionError(f"docker-compose.yml needs ${name} from the host ({word or 'no default'})")
    return re.sub(r"\$\{(\w+)(?:(:?[-?])([^}]*))?\}", substitute, value)


def _environment(service: str) -> dict[str, str]:
    """What a cobot container of ``service`` sees: the image's ENV, then the service's."""
    environment = SERVICES[service].get("environment", {})
    if isinstance(environment, list):
        environment = dict(item.partition("=")[::2] for item in environment)
    return {**_image_environment(), **{k: _interpolate(str(v)) for k, v in environment.items()}}


@pytest.fixture
def container_environment(monkeypatch):
    """``enter(service)``: this process's environment becomes that of the service's container
    (as far as COBOT_* goes); returns its Settings."""
    def enter(service: str) -> Settings:
        for name in [n for n in os.environ if n.startswith("COBOT_")]:
            monkeypatch.delenv(name)
        for name, value in _environment(service).items():
            monkeypatch.setenv(name, value)
        return Settings()

    return enter


def _argv(service: str) -> list[str]:
    entrypoint = SERVICES[service].get("entrypoint", _exec_form("ENTRYPOINT"))
    command = SERVICES[service].get("command", _exec_form("CMD"))
    assert isinstance(command, list), f"{service}: give the command as a list (exec form)"
    return list(entrypoint) + list(command)


def test_compose_runs_postgres_redis_the_server_and_workers_from_the_dockerfile():
    assert {"postgres", "redis", *COBOT_SERVICES} <= set(SERVICES)
    for service in COBOT_SERVICES:
        assert SERVICES[service]["build"] in (".", {"context": "."}), service
    assert DOCKERFILE["FROM"][-1].startswith("python:3.11-slim")


def test_the_image_s_default_command_is_cobot_serve():
    argv = _exec_form("ENTRYPOINT") + _exec_form("CMD")
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    assert argv[0] in scripts and scripts[argv[0]] == "server.cli:main"
    assert cli.build_parser().parse_args(argv[1:]).command == "serve"


@pytest.mark.parametrize("service", sorted(COBOT_SERVICES))
def test_each_service_runs_a_real_cobot_command(service):
    argv = _argv(service)
    assert argv[0] == "cobot"
    args = cli.build_parser().parse_args(argv[1:])  # exits (fails the test) on anything unknown
    assert args.command == COBOT_SERVICES[service]


@pytest.mark.parametrize("service", sorted(COBOT_SERVICES))
def test_the_services_are_configured_by_settings_alone(service, container_environment):
    environment = _environment(service)
    assert all(name.startswith("COBOT_") for name in SERVICES[service].get("environment", {})), \
        "configure the cobot services only through COBOT_* variables"
    unknown = [name for name in environment
               if name.startswith("COBOT_")
               and name.removeprefix("COBOT_").lower() not in Settings.model_fields]
    assert unknown == [], f"not settings (server/core/config.py): {unknown}"
    container_environment(service)  # and they validate


def test_server_and_workers_share_postgresql_and_the_redis_queue(container_environment):
    server, worker = container_environment("server"), container_environment("worker")
    for name in ("database_url", "redis_url", "queue_name"):
        assert getattr(server, name) == getattr(worker, name), name
    assert server.database_url.startswith("postgresql+psycopg://")
    assert "@postgres:" in server.database_url and server.redis_url.startswith("redis://redis:")
    assert server.embedded_worker is False  # the workers train


def test_the_server_listens_on_the_network_so_the_token_is_required(container_environment, monkeypatch):
    token = SERVICES["server"]["environment"]["COBOT_API_TOKEN"]
    assert re.fullmatch(r"\$\{COBOT_API_TOKEN:\?[^}]+\}", token), \
        "take COBOT_API_TOKEN from the host, and refuse to start without it"
    settings = container_environment("server")
    assert not cli.is_loopback(settings.host)

    import uvicorn

    runs = []
    monkeypatch.setattr(uvicorn, "run", lambda app, **kwargs: runs.append(kwargs))
    argv = _argv("server")[1:]
    monkeypatch.delenv("COBOT_API_TOKEN")
    assert cli.main(argv) == 2 and runs == []  # the very command, without a token: refused
    monkeypatch.setenv("COBOT_API_TOKEN", TOKEN)
    assert cli.main(argv) == 0
    assert (runs[0]["host"], runs[0]["port"]) == (settings.host, settings.port)
    published = [str(p).rsplit(":", 1)[-1] for p in SERVICES["server"].get("ports", [])]
    assert str(settings.port) in published


def test_the_server_health_check_probes_a_route_that_needs_no_token(container_environment):
    settings = container_environment("server")
    check = " ".join(SERVICES["server"]["healthcheck"]["test"])
    url = re.search(r"http://(127\.0\.0\.1|localhost):(\d+)(/[^'\"\s]*)", check)
    assert url, f"no loopback URL in the health check {check!r}"
    port, path = int(url.group(2)), url.group(3)
    assert port == settings.port
    app = create_app(settings)  # routes and middleware only: the lifespan does not run here
    assert path in app.openapi()["paths"]
    client = TestClient(app, raise_server_exceptions=False)
    assert client.get("/api/training-runs").status_code == 401  # the token is enforced...
    assert client.get(path).status_code != 401                   # ...but not on the health check


@pytest.mark.parametrize("service", sorted(COBOT_SERVICES))
def test_services_start_once_postgres_and_redis_are_healthy(service):
    depends_on = SERVICES[service]["depends_on"]
    for dependency in ("postgres", "redis"):
        assert depends_on[dependency]["condition"] == "service_healthy"
        assert SERVICES[dependency]["healthcheck"]["test"]
    assert "healthcheck" in SERVICES["server"]


def test_the_database_is_kept_on_a_named_volume():
    volumes = [str(v).split(":") for v in SERVICES["postgres"]["volumes"]]
    named = [name for name, target, *_ in volumes if target == "/var/lib/postgresql/data"]
    assert named and named[0] in COMPOSE["volumes"]


def test_workers_scale_with_docker_compose_up_scale():
    worker = SERVICES["worker"]
    assert not {"container_name", "ports", "hostname"} & set(worker), \
        "a name, a host port or a host name of its own stops `--scale worker=N`"


def test_the_image_installs_the_project_with_the_pinned_cpu_torch():
    dependencies = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    torch_pin = next(d for d in dependencies if d.startswith("torch=="))
    installs = [run for run in DOCKERFILE["RUN"] if "pip install" in run]
    assert any(torch_pin in run and "--extra-index-url https://download.pytorch.org/whl/cpu" in run
               for run in installs)
    assert any(re.search(r"pip install .*-e \.(\s|$)", run) for run in installs)
    # Editable, so that the migrations and the page are found beside the code: copy them all.
    copied = {part.rstrip("/") for line in DOCKERFILE["COPY"] for part in line.split()}
    for folder in ("server", "workers", "sim_backend", "migrations", "frontend"):
        assert folder in copied, f"the Dockerfile does not COPY {folder}/"
