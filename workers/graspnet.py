"""GraspNet (seed 001, section 4.2): a small fully convolutional grasp-quality and angle network.

Four 5x5 convolutions with stride 2 and no padding (8, 8, 16, 16 filters), an average pooling
layer, and two fully connected layers written as 1x1 convolutions. A 128x128 crop gives one output
cell; a 480x640 frame gives a 23x33 map in one forward pass, cell ``(r, c)`` being exactly the
output of the 128x128 window whose top-left corner is at pixel ``(16 r, 16 c)``: without padding
no window sees anything outside itself, so the full-frame map and the crop-by-crop sliding window
agree to rounding error (the training crops and the inference windows are the same thing).

Outputs per cell: ``Q`` (sigmoid, grasp quality in [0, 1]), ``O1 = cos 2Phi`` (sigmoid) and
``O2 = sin 2Phi`` (tanh). As in the paper, ``Phi`` is limited to [-pi/4, pi/4], so ``2 Phi`` lies in
[-pi/2, pi/2] and ``cos 2Phi`` in [0, 1]: the sigmoid's range *is* the valid range of O1, no
rescaling needed, and ``Phi = atan2(O2, O1) / 2`` then always falls in [-pi/4, pi/4].

Angle convention (shared with :mod:`workers.dataset`): ``Phi`` is the angle by which the object in
the window appears turned *counter-clockwise on the displayed image* (x right, y down) relative to
the demonstration's hover frame. To align the gripper, rotate the camera about its optical axis so
that the image content turns by ``-Phi``.

Images are RGB uint8 HxWx3 outside this module; :func:`frame_to_tensor` turns them into the
model's input (float in [0, 1], NCHW) and the model normalises that itself (:func:`normalise`),
so every caller feeds the same thing.
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

CROP = 128            # training crop, and the sliding window the map cells stand for
STRIDE = 16           # pixels between neighbouring map cells (four stride-2 layers)
KERNEL = 5
PHI_LIMIT = math.pi / 4
DEFAULT_CHANNELS = (8, 8, 16, 16)
DEFAULT_FC_WIDTH = 32

# Input normalisation, the only place it is defined: x in [0, 1] -> (x - MEAN) / STD. The model
# applies it by folding it into the first convolution's weights (exact, as that convolution has no
# padding), which saves two passes over every input batch.
MEAN = 0.5
STD = 0.25


def normalise(x: torch.Tensor) -> torch.Tensor:
    return (x - MEAN) / STD


def _normalised_conv(conv: nn.Conv2d, x: torch.Tensor) -> torch.Tensor:
    """``conv(normalise(x))`` computed as a convolution of ``x`` itself."""
    weight = conv.weight / STD
    bias = conv.bias - MEAN * weight.sum((1, 2, 3))
    return F.conv2d(x, weight, bias, conv.stride)


def feature_size(size: int, layers: int = 4) -> int:
    """Side of the last convolution's feature plane for an input side of ``size`` pixels."""
    for _ in range(layers):
        size = (size - KERNEL) // 2 + 1
    return size


POOL = feature_size(CROP)  # 5: pooling a 128 crop's 5x5 feature plane gives exactly one cell


def map_size(height: int, width: int) -> tuple[int, int]:
    """Output map size for an input of ``height`` x ``width``: 480x640 -> 23x33."""
    return feature_size(height) - POOL + 1, feature_size(width) - POOL + 1


class GraspNet(nn.Module):
    """Input: float N x 3 x H x W in [0, 1] (H, W >= 128). Output: N x 3 x h x w with
    channel 0 = Q, 1 = cos 2Phi, 2 = sin 2Phi."""

    def __init__(self, channels: Sequence[int] = DEFAULT_CHANNELS, fc_width: int = DEFAULT_FC_WIDTH):
        super().__init__()
        channels = tuple(int(c) for c in channels)
        if len(channels) != 4 or min(channels) < 1 or fc_width < 1:
            raise ValueError(f"GraspNet needs 4 positive channel counts and fc_width >= 1, "
                             f"got channels={channels}, fc_width={fc_width}")
        self.channels = channels
        self.fc_width = int(fc_width)
        layers: list[nn.Module] = []
        previous = 3
        for c in channels:
            layers += [nn.Conv2d(previous, c, KERNEL, stride=2), nn.ReLU(inplace=True)]
            previous = c
        self.features = nn.Sequential(*layers)
        self.pool = nn.AvgPool2d(POOL, stride=1)
        self.fc1 = nn.Conv2d(previous, self.fc_width, 1)
        self.fc2 = nn.Conv2d(self.fc_width, 3, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        first, *rest = self.features
        x = F.relu(_normalised_conv(first, x), inplace=True)
        for layer in rest[1:]:
            x = layer(x)
        x = F.relu(self.fc1(self.pool(x)), inplace=True)
        x = self.fc2(x)
        return torch.cat([torch.sigmoid(x[:, 0:1]), torch.sigmoid(x[:, 1:2]), torch.tanh(x[:, 2:3])], 1)


# --- angles ---------------------------------------------------------------------------------

def encode_angle(phi: torch.Tensor) -> torch.Tensor:
    """Training targets (cos 2Phi, sin 2Phi) for angles ``phi`` (clamped to [-pi/4, pi/4]);
    shape ``phi.shape + (2,)``."""
    phi = phi.clamp(-PHI_LIMIT, PHI_LIMIT)
    # cos(pi/2) is -4e-8 in float32: keep the target inside the sigmoid's range
    return torch.stack([torch.cos(2 * phi).clamp_min(0.0), torch.sin(2 * phi)], -1)


def decode_angle(o1, o2):
    """``Phi = atan2(O2, O1) / 2`` in [-pi/4, pi/4] (O1 = cos 2Phi >= 0 from the sigmoid).
    Works on floats, numpy arrays and tensors alike."""
    if isinstance(o1, torch.Tensor) or isinstance(o2, torch.Tensor):
        return (0.5 * torch.atan2(torch.as_tensor(o2), torch.as_tensor(o1))).clamp(-PHI_LIMIT, PHI_LIMIT)
    phi = 0.5 * np.arctan2(o2, o1)
    return (float(np.clip(phi, -PHI_LIMIT, PHI_LIMIT)) if np.ndim(phi) == 0
            else np.clip(phi, -PHI_LIMIT, PHI_LIMIT))


# --- frames and maps ------------------------------------------------------------------------

def frame_to_tensor(rgb_frame: np.ndarray) -> torch.Tensor:
    """RGB uint8 H x W x 3 -> float 1 x 3 x H x W in [0, 1]."""
    frame = np.asarray(rgb_frame)
    if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
        raise ValueError(f"expected an RGB uint8 H x W x 3 frame, got {frame.dtype} {frame.shape}")
    if frame.shape[0] < CROP or frame.shape[1] < CROP:
        raise ValueError(f"frame {frame.shape[1]}x{frame.shape[0]} is smaller than the {CROP}x{CROP} window")
    return torch.from_numpy(np.ascontiguousarray(frame)).permute(2, 0, 1).unsqueeze(0).float().div_(255.0)


def cell_to_pixel(row: float, col: float) -> tuple[float, float]:
    """Centre of map cell ``(row, col)``'s 128x128 window in frame pixels ``(x, y)``, with pixel
    centres at integer coordinates: cell (11, 16) of a 480x640 frame is (319.5, 239.5), the
    frame's centre."""
    offset = (CROP - 1) / 2
    return STRIDE * col + offset, STRIDE * row + offset


def pixel_to_cell(x: float, y: float) -> tuple[float, float]:
    """Inverse of :func:`cell_to_pixel` (fractional ``(row, col)``)."""
    offset = (CROP - 1) / 2
    return (y - offset) / STRIDE, (x - offset) / STRIDE


def centre_cell(height: int, width: int) -> tuple[float, float]:
    """The (possibly fractional) cell whose window is centred on the frame."""
    return pixel_to_cell((width - 1) / 2, (height - 1) / 2)


class Grasp(NamedTuple):
    row: int
    col: int
    q: float
    angle: float

    @property
    def pixel(self) -> tuple[float, float]:
        """``(x, y)`` of the window centre in frame pixels."""
        return cell_to_pixel(self.row, self.col)


def prepare_for_inference(model: GraspNet) -> GraspNet:
    """Evaluation mode and channels-last weights (faster full-frame passes on CPU; measured by
    ``cobot bench inference``). Returns the same module."""
    model.eval()
    return model.to(memory_format=torch.channels_last)


def predict(model: GraspNet, rgb_frame: np.ndarray) -> torch.Tensor:
    """Raw output 3 x h x w for one RGB uint8 frame."""
    x = frame_to_tensor(rgb_frame)
    if model.features[0].weight.is_contiguous(memory_format=torch.channels_last):
        x = x.contiguous(memory_format=torch.channels_last)
    with torch.inference_mode():
        return model(x)[0].contiguous()


def heat_map(model: GraspNet, rgb_frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(q_map, angle_map)``, both float32 h x w (23 x 33 for 480x640): grasp quality and Phi in
    radians per cell."""
    out = predict(model, rgb_frame)
    angle = decode_angle(out[1], out[2])
    return out[0].numpy().astype(np.float32), angle.numpy().astype(np.float32)


def best_grasp(q_map: np.ndarray, angle_map: np.ndarray) -> Grasp:
    """The cell with the highest Q: ``(row, col, q, angle)``; :attr:`Grasp.pixel` gives its
    window centre in the frame."""
    q_map = np.asarray(q_map)
    row, col = np.unravel_index(int(np.argmax(q_map)), q_map.shape)
    return Grasp(int(row), int(col), float(q_map[row, col]), float(np.asarray(angle_map)[row, col]))


# --- weights as bytes (they live in the database) -------------------------------------------

def state_dict_to_bytes(state_dict: dict) -> bytes:
    buffer = io.BytesIO()
    # Contiguous CPU copies: the bytes must not depend on the memory format used for inference.
    torch.save({k: v.detach().cpu().contiguous() if isinstance(v, torch.Tensor) else v
                for k, v in state_dict.items()}, buffer)
    return buffer.getvalue()


def state_dict_from_bytes(data: bytes) -> dict:
    return torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)


def model_to_bytes(model: GraspNet) -> bytes:
    return state_dict_to_bytes(model.state_dict())


def model_from_bytes(data: bytes) -> GraspNet:
    """A GraspNet with the weights in ``data``, its layer sizes read from the weights."""
    state = state_dict_from_bytes(data)
    try:
        channels = tuple(int(state[f"features.{2 * i}.weight"].shape[0]) for i in range(4))
        fc_width = int(state["fc1.weight"].shape[0])
    except KeyError as exc:
        raise ValueError(f"not GraspNet weights: no {exc.args[0]!r}") from None
    model = GraspNet(channels, fc_width)
    model.load_state_dict(state)
    return model
