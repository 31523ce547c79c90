"""The simulated scene: objects on the table, their poses, randomisation and presets."""

from fastapi import APIRouter, Response, status

from server.api.deps import SceneServiceDep
from server.api.schemas.scene import (
    AddObjectRequest,
    FixtureOut,
    LibraryEntryOut,
    LibraryOut,
    ObjectPoseRequest,
    RandomizeRequest,
    ResetSceneRequest,
    SceneObjectOut,
)

router = APIRouter(prefix="/scene", tags=["scene"])

UNKNOWN_OBJECT = {404: {"description": "no object of that name (the message lists those present)"}}


@router.get("/objects", response_model=list[SceneObjectOut])
def list_objects(scene: SceneServiceDep) -> list[SceneObjectOut]:
    return [SceneObjectOut.from_info(info) for info in scene.objects()]


@router.get("/fixtures", response_model=list[FixtureOut])
def list_fixtures(scene: SceneServiceDep) -> list[FixtureOut]:
    """The fixed bodies a script plans around: the table (its top is ``aabb_max[2]``) and the bin."""
    return [FixtureOut.from_fixture(f) for f in scene.fixtures()]


@router.get("/library", response_model=LibraryOut)
def library(scene: SceneServiceDep) -> LibraryOut:
    """Objects that can be added by name, and the scene presets."""
    return LibraryOut(objects=[LibraryEntryOut.from_spec(s) for s in scene.library()],
                      presets=scene.presets())


@router.post("/objects", response_model=SceneObjectOut, status_code=status.HTTP_201_CREATED,
             responses={409: {"description": "name already taken"}})
def add_object(body: AddObjectRequest, scene: SceneServiceDep) -> SceneObjectOut:
    """Add a library object (or any URDF by path); without a position it goes to a random spot."""
    return SceneObjectOut.from_info(scene.add(body.kind, body.name, body.position, body.yaw))


@router.delete("/objects/{name}", status_code=status.HTTP_204_NO_CONTENT, responses=UNKNOWN_OBJECT)
def remove_object(name: str, scene: SceneServiceDep) -> Response:
    scene.remove(name)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.put("/objects/{name}/pose", response_model=SceneObjectOut, responses=UNKNOWN_OBJECT)
def set_object_pose(name: str, body: ObjectPoseRequest, scene: SceneServiceDep) -> SceneObjectOut:
    """Place an object: ``position`` [x, y] rests it on the table; give a yaw or a quaternion."""
    return SceneObjectOut.from_info(scene.set_pose(name, body.position, body.yaw, body.orientation))


@router.post("/objects/{name}/randomize", response_model=SceneObjectOut, responses=UNKNOWN_OBJECT)
def randomize_object(name: str, scene: SceneServiceDep,
                     body: RandomizeRequest | None = None) -> SceneObjectOut:
    """Put an object at a uniformly random pose in the ranges (default: the placement region,
    any yaw); the same seed gives the same pose."""
    body = body or RandomizeRequest()
    return SceneObjectOut.from_info(
        scene.randomize(name, body.x_range, body.y_range, body.yaw_range, body.seed))


@router.post("/reset", response_model=list[SceneObjectOut])
def reset_scene(scene: SceneServiceDep, body: ResetSceneRequest | None = None) -> list[SceneObjectOut]:
    """Remove every object and place a preset's."""
    body = body or ResetSceneRequest()
    return [SceneObjectOut.from_info(info) for info in scene.reset(body.preset)]
