"""Response bodies of the camera endpoints (:mod:`server.api.routes.camera`)."""

from __future__ import annotations

import math

from pydantic import BaseModel, Field


class CameraInfoOut(BaseModel):
    """The wrist camera's pinhole model and mount: enough to compute where a pixel looks."""

    width: int
    height: int
    vertical_fov_deg: float
    fx: float = Field(description="focal length in pixels along x (square pixels: fx = fy)")
    fy: float
    cx: float = Field(description="principal point, pixels (pixel centres at integers)")
    cy: float
    near: float = Field(description="depth range the depth image covers, metres")
    far: float
    mount_position: list[float] = Field(description="camera position in the end-effector frame, metres")
    convergence_distance: float = Field(description="the optical axis crosses the approach (EE z) axis "
                                        "this far beyond the grasp point, metres: hovering that far above "
                                        "an object puts it at the image centre")
    optical_axis: list[float] = Field(description="viewing direction in the EE frame (unit vector)")
    image_up: list[float] = Field(description="image up (-y of the image) in the EE frame (unit vector)")
    image_axes: str = Field("image right = EE +y, image down = EE -x", description="how image axes map "
                            "to end-effector axes, roughly (exactly: optical_axis and image_up)")

    @classmethod
    def from_spec(cls, spec) -> CameraInfoOut:
        """``spec``: a :class:`sim_backend.camera.WristCameraSpec`."""
        f = spec.height / 2 / math.tan(math.radians(spec.vertical_fov_deg) / 2)
        eye, forward, up = spec.camera_in_ee()
        return cls(width=spec.width, height=spec.height, vertical_fov_deg=spec.vertical_fov_deg, fx=f, fy=f,
                   cx=(spec.width - 1) / 2, cy=(spec.height - 1) / 2, near=spec.near, far=spec.far,
                   mount_position=[float(v) for v in eye], convergence_distance=spec.convergence_distance,
                   optical_axis=[float(v) for v in forward], image_up=[float(v) for v in up])
