"""Settings: defaults, COBOT_* environment variables, validation."""

from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import ValidationError

from server.core.config import Settings


@pytest.fixture(autouse=True)
def clean_environment(monkeypatch):
    for name in ("HOST", "PORT", "DATA_DIR", "DATABASE_URL", "CAMERA_FPS", "REALTIME", "API_TOKEN",
                 "CORS_ORIGINS", "MAX_BODY_BYTES"):
        monkeypatch.delenv(f"COBOT_{name}", raising=False)


def test_defaults_listen_on_loopback_with_sqlite_in_the_data_dir():
    settings = Settings()
    assert (settings.host, settings.port, settings.camera_fps) == ("127.0.0.1", 8000, 15)
    assert (settings.camera_width, settings.camera_height) == (640, 480)
    assert settings.realtime is True and settings.api_token is None and settings.redis_url is None
    assert settings.data_dir == Path("~/.cobot").expanduser()
    assert settings.database_url == f"sqlite:///{settings.data_dir / 'cobot.db'}"


def test_environment_variables_with_the_cobot_prefix_override_defaults(monkeypatch, tmp_path):
    monkeypatch.setenv("COBOT_PORT", "9123")
    monkeypatch.setenv("COBOT_REALTIME", "false")
    monkeypatch.setenv("COBOT_DATA_DIR", str(tmp_path))
    settings = Settings()
    assert settings.port == 9123 and settings.realtime is False
    assert settings.database_url == f"sqlite:///{tmp_path / 'cobot.db'}"


def test_an_explicit_database_url_is_kept(monkeypatch):
    monkeypatch.setenv("COBOT_DATABASE_URL", "postgresql+psycopg://cobot@db/cobot")
    assert Settings().database_url == "postgresql+psycopg://cobot@db/cobot"


@pytest.mark.parametrize("field, value", [("camera_fps", 0), ("camera_fps", 61), ("port", 0),
                                          ("camera_width", 10), ("camera_height", 5000),
                                          ("renderer", "opengl"), ("scene_preset", "")])
def test_invalid_values_are_rejected(field, value):
    with pytest.raises(ValidationError, match=field):
        Settings(**{field: value})


def test_token_is_not_shown_in_the_repr():
    assert "s3cret" not in repr(Settings(api_token="s3cret"))


def test_default_controllers_must_name_every_action():
    from pydantic import ValidationError

    with pytest.raises(ValidationError, match="exactly the actions"):
        Settings(default_controllers={"move": "joint"})
    assert Settings().default_controllers["pick"] == "smart_grasp"


@pytest.mark.parametrize("value", ["http://hmi.local:3000, https://mes.example/",
                                   '["http://hmi.local:3000", "https://mes.example"]'])
def test_cors_origins_come_comma_separated_or_as_a_json_list(monkeypatch, value):
    monkeypatch.setenv("COBOT_CORS_ORIGINS", value)
    assert Settings().cors_origins == ["http://hmi.local:3000", "https://mes.example"]


def test_cors_origins_and_body_limit_defaults():
    settings = Settings()
    assert settings.cors_origins == [] and settings.max_body_bytes == 1024 * 1024


@pytest.mark.parametrize("origin", ["hmi.local", "http://hmi.local/page", "ftp://hmi.local"])
def test_a_cors_origin_that_is_not_an_origin_is_rejected(monkeypatch, origin):
    monkeypatch.setenv("COBOT_CORS_ORIGINS", origin)
    with pytest.raises(ValidationError, match="is not an origin: give scheme://host"):
        Settings()


def test_cors_origins_that_are_not_json_say_so(monkeypatch):
    monkeypatch.setenv("COBOT_CORS_ORIGINS", '["http://hmi.local"')
    with pytest.raises(ValidationError, match="cors_origins"):
        Settings()


def test_the_3d_view_is_on_by_default_on_port_8080_and_can_be_turned_off(monkeypatch):
    monkeypatch.delenv("COBOT_VISER_ENABLED", raising=False)  # the tests turn it off (tests/conftest.py)
    monkeypatch.delenv("COBOT_VISER_PORT", raising=False)
    settings = Settings()
    assert settings.viser_enabled is True and settings.viser_port == 8080
    monkeypatch.setenv("COBOT_VISER_ENABLED", "false")
    monkeypatch.setenv("COBOT_VISER_PORT", "0")  # any free port
    settings = Settings()
    assert settings.viser_enabled is False and settings.viser_port == 0
    for port in (-1, 65536):
        with pytest.raises(ValidationError, match="viser_port"):
            Settings(viser_port=port)
