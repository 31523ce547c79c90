"""`cobot serve` upgrades the schema at start-up."""

from fastapi.testclient import TestClient

from server.core.config import Settings
from server.db.engine import make_engine
from server.db.migrate import current_revision, head_revision
from server.main import create_app


def test_app_start_up_migrates_a_fresh_database_to_head(robot, tmp_path):
    settings = Settings(data_dir=tmp_path / "fresh", realtime=False)
    assert not (tmp_path / "fresh" / "cobot.db").exists()
    with TestClient(create_app(settings, robot=robot)) as client:
        assert client.get("/api/health").status_code == 200
    engine = make_engine(settings.database_url)
    try:
        assert current_revision(engine) == head_revision(settings.database_url)
    finally:
        engine.dispose()
