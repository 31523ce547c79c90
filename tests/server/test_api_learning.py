"""What a pick step's network learned, through the API: its heat map on a stored or a live frame
(JSON and a PNG overlay) and the preview of its training samples, on SQLite and PostgreSQL."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from server.db.models import Step
from server.services import training_runs as runs
from server.services.frames import decode_png
from workers.graspnet import best_grasp, cell_to_pixel, heat_map, model_from_bytes

FRAME = (480, 640)
MAP = [23, 33]
TILE = 128 + 2 * 3  # a preview tile: the crop and its border (workers.dataset.preview_grid)
POSITIVE_BORDER, OTHER_DEMO_BORDER = (40, 200, 40), (240, 150, 0)
NEGATIVE_BORDERS = {(220, 40, 40), OTHER_DEMO_BORDER, (200, 40, 200)}


def decode(data: bytes) -> np.ndarray:
    bgr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    assert bgr is not None, "not a decodable image"
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def train_in_process(database, step_id: int, config: dict) -> int:
    """A real training run of ``step_id``, executed here (no queue): its id."""
    with database.session() as session:
        run = runs.create_run(session, step_id, config)
    assert runs.execute_run(database.url, run.id, "test-worker") == "succeeded"
    return run.id


@pytest.fixture(scope="module", params=["sqlite", "postgresql"])
def api(request, app_factory):
    return app_factory(request.param, embedded_worker=False)


@pytest.fixture(scope="module")
def trained(api, pick_demonstration):
    """A pick step trained for 20 iterations: (app, client, demonstration, move step, pick step, run)."""
    app, client = api
    demo, move, pick = pick_demonstration(app.state.database)
    run_id = train_in_process(app.state.database, pick, {"iterations": 20, "batch_size": 16,
                                                         "checkpoint_every": 10, "eval_samples": 32})
    return app, client, demo, move, pick, run_id


def hover_frame(app, move_step: int) -> tuple[int, np.ndarray]:
    with app.state.database.session() as session:
        step = session.get(Step, move_step)
        return step.frame_id, decode_png(step.frame.png)


def url(demo: int, step: int, what: str = "heatmap") -> str:
    return f"/api/demonstrations/{demo}/steps/{step}/{what}"


# -- heat maps --------------------------------------------------------------------------------


def test_the_heat_map_of_the_hover_frame_is_the_latest_weights_on_that_frame(trained):
    app, client, demo, move, pick, run_id = trained
    response = client.get(url(demo, pick), params={"source": "stored"})
    assert response.status_code == 200, response.text
    heat = response.json()

    frame_id, frame = hover_frame(app, move)
    assert heat["run_id"] == run_id and heat["iteration"] == 20 and heat["step_id"] == pick
    assert heat["source"] == "stored" and heat["frame_id"] == frame_id
    assert (heat["frame_height"], heat["frame_width"]) == FRAME and heat["shape"] == MAP
    assert len(heat["q_map"]) == 23 and {len(row) for row in heat["q_map"] + heat["angle_map"]} == {33}
    with app.state.database.session() as session:
        model = model_from_bytes(runs.latest_weights(session, pick)).eval()
    q_map, angle_map = heat_map(model, frame)
    np.testing.assert_allclose(heat["q_map"], q_map, atol=1e-4)
    np.testing.assert_allclose(heat["angle_map"], angle_map, atol=1e-4)
    best = heat["best"]
    expected = best_grasp(q_map, angle_map)
    assert (best["row"], best["col"]) == (expected.row, expected.col)
    assert best["q"] == pytest.approx(q_map.max(), abs=1e-4)
    assert best["angle"] == pytest.approx(angle_map[expected.row, expected.col], abs=1e-4)
    assert (best["x"], best["y"]) == (16 * best["col"] + 63.5, 16 * best["row"] + 63.5)


def test_the_heat_map_of_the_live_camera_is_computed_on_a_fresh_frame(trained):
    _, client, demo, _, pick, run_id = trained
    heat = client.get(url(demo, pick)).json()
    assert heat["source"] == "live" and heat["frame_id"] is None and heat["run_id"] == run_id
    assert (heat["frame_height"], heat["frame_width"]) == FRAME and heat["shape"] == MAP
    assert all(0.0 <= q <= 1.0 for row in heat["q_map"] for q in row)
    assert all(abs(a) <= math.pi / 4 + 1e-4 for row in heat["angle_map"] for a in row)


def test_any_stored_frame_can_be_mapped_by_its_id(trained, pick_demonstration):
    app, client, demo, _, pick, _ = trained
    _, other_move, _ = pick_demonstration(app.state.database, seed=5, name="elsewhere")
    other_frame_id, other_frame = hover_frame(app, other_move)
    heat = client.get(url(demo, pick), params={"frame_id": other_frame_id}).json()  # implies stored
    assert heat["source"] == "stored" and heat["frame_id"] == other_frame_id
    own = client.get(url(demo, pick), params={"source": "stored"}).json()
    assert heat["q_map"] != own["q_map"]


def test_the_png_is_the_frame_under_the_q_map_with_the_best_grasp_marked(trained):
    app, client, demo, move, pick, run_id = trained
    response = client.get(url(demo, pick), params={"source": "stored", "format": "png"})
    assert response.status_code == 200 and response.headers["content-type"] == "image/png"
    assert response.headers["x-training-run"] == str(run_id)
    assert response.headers["x-checkpoint-iteration"] == "20"
    overlay = decode(response.content)
    _, frame = hover_frame(app, move)
    assert overlay.shape == frame.shape
    # the strip no window is centred on keeps the frame's pixels; the grid in between is coloured
    np.testing.assert_array_equal(overlay[:40, :40], frame[:40, :40])
    first_x, first_y = (math.ceil(v) for v in cell_to_pixel(0, 0))
    assert np.abs(overlay[first_y:first_y + 40, first_x:first_x + 40].astype(int)
                  - frame[first_y:first_y + 40, first_x:first_x + 40]).mean() > 10
    best = client.get(url(demo, pick), params={"source": "stored"}).json()["best"]
    assert tuple(overlay[round(best["y"]), round(best["x"])]) == (255, 255, 255)  # the dot


def test_repeated_heat_maps_load_the_weights_once_until_a_newer_checkpoint(trained):
    app, client, demo, _, pick, run_id = trained
    models = app.state.grasp_models
    client.get(url(demo, pick), params={"source": "stored"}).raise_for_status()
    loads = models.loads
    for _ in range(3):
        assert client.get(url(demo, pick), params={"source": "stored"}).json()["run_id"] == run_id
    assert models.loads == loads

    newer = train_in_process(app.state.database, pick, {"iterations": 10, "batch_size": 8,
                                                        "checkpoint_every": 10, "eval_samples": 16})
    heat = client.get(url(demo, pick), params={"source": "stored"}).json()
    assert heat["run_id"] == newer and heat["iteration"] == 10 and models.loads == loads + 1


def test_a_step_without_weights_is_409_saying_to_train_it_first(api, pick_demonstration):
    app, client = api
    demo, _, pick = pick_demonstration(app.state.database, seed=2, name="untrained")
    response = client.get(url(demo, pick))
    assert response.status_code == 409
    assert "train the step first" in response.json()["detail"]
    assert f"/api/demonstrations/{demo}/steps/{pick}/train" in response.json()["detail"]


@pytest.mark.parametrize("params, status, message", [
    ({"source": "sideways"}, 422, "query.source"),
    ({"format": "gif"}, 422, "query.format"),
    ({"frame_id": "one"}, 422, "query.frame_id"),
    ({"source": "live", "frame_id": 1}, 422, "use source=stored"),
    ({"frame_id": 999_999}, 404, "frame 999999 does not exist"),
    ({"frame_id": -1}, 404, "frame -1 does not exist"),
])
def test_bad_heat_map_parameters_say_what_to_fix(trained, params, status, message):
    _, client, demo, _, pick, _ = trained
    response = client.get(url(demo, pick), params=params)
    assert response.status_code == status and message in response.json()["detail"], response.text


def test_heat_maps_of_unknown_ids_are_404_and_of_a_move_step_422(trained):
    _, client, demo, move, pick, _ = trained
    assert client.get(url(demo + 1000, pick)).status_code == 404
    assert client.get(url(demo, 999_999)).status_code == 404
    response = client.get(url(demo, move))
    assert response.status_code == 422 and "only pick steps" in response.json()["detail"]


# -- the dataset preview ----------------------------------------------------------------------


@pytest.mark.parametrize("n, columns, grid", [(16, None, (2, 8)), (5, None, (1, 5)), (6, 4, (2, 4))])
def test_the_dataset_preview_is_a_grid_of_positives_above_negatives(trained, n, columns, grid):
    _, client, demo, _, pick, _ = trained
    params = {"n": n, "seed": 3, **({"columns": columns} if columns else {})}
    response = client.get(url(demo, pick, "dataset-preview"), params=params)
    assert response.status_code == 200 and response.headers["content-type"] == "image/png"
    rows, cols = grid
    image = decode(response.content)
    assert image.shape == (2 * rows * TILE + 6, cols * TILE, 3)
    assert tuple(image[1, 1]) == POSITIVE_BORDER
    assert tuple(image[rows * TILE + 6 + 1, 1]) in NEGATIVE_BORDERS


def test_the_same_seed_gives_the_same_preview_and_another_seed_another(trained):
    _, client, demo, _, pick, _ = trained
    first, again, other = (client.get(url(demo, pick, "dataset-preview"), params={"n": 4, "seed": s}).content
                           for s in (7, 7, 8))
    assert first == again and first != other


def test_other_demonstrations_hover_frames_show_as_negatives(trained, pick_demonstration):
    app, client, demo, _, pick, _ = trained
    pick_demonstration(app.state.database, seed=9, name="another object")
    image = decode(client.get(url(demo, pick, "dataset-preview"), params={"n": 64, "columns": 16}).content)
    top, bottom = image[:image.shape[0] // 2], image[image.shape[0] // 2:]
    other_demo = np.array(OTHER_DEMO_BORDER, np.uint8)
    assert (bottom == other_demo).all(axis=-1).any() and not (top == other_demo).all(axis=-1).any()


@pytest.mark.parametrize("params, message", [({"n": 0}, "query.n"), ({"n": 65}, "query.n"),
                                             ({"seed": -1}, "query.seed"),
                                             ({"columns": 17}, "query.columns")])
def test_bad_preview_parameters_are_422_naming_them(trained, params, message):
    _, client, demo, _, pick, _ = trained
    response = client.get(url(demo, pick, "dataset-preview"), params=params)
    assert response.status_code == 422 and message in response.json()["detail"]


def test_previews_of_a_move_step_or_a_pick_without_hover_frame_are_422_and_unknown_ids_404(
        trained, pick_demonstration):
    app, client, demo, move, pick, _ = trained
    response = client.get(url(demo, move, "dataset-preview"))
    assert response.status_code == 422 and "only pick steps" in response.json()["detail"]
    blind_demo, _, blind_pick = pick_demonstration(app.state.database, hover_frame=False)
    response = client.get(url(blind_demo, blind_pick, "dataset-preview"))
    assert response.status_code == 422 and "no hover frame" in response.json()["detail"]
    assert client.get(url(demo, 999_999, "dataset-preview")).status_code == 404
    assert client.get(url(demo + 1000, pick, "dataset-preview")).status_code == 404


# -- the Smart grasp controller's live view ------------------------------------------------------


def test_the_live_servo_view_is_404_until_the_smart_grasp_controller_has_run(api):
    _, client = api
    for path in ("/api/smart-grasp/live", "/api/smart-grasp/live.png"):
        response = client.get(path)
        assert response.status_code == 404 and "replay a pick step" in response.json()["detail"]
