"""Training samples from a pick step's hover frame(s) (seed 001, section 4.1).

* Positives: 128x128 crops at the frame centre (where the operator put the object; moved by up
  to ``positive_shift`` px, as the object will rarely sit exactly on a map cell at replay),
  rotated by a random angle, label ``Q = 1`` and the angle ``Phi``; from the step's hover frame
  and its extra examples alike.
* Negatives (``Q = 0``; their angle is meaningless and masked out of the angle loss):
  - rotated crops anywhere in the same frames whose centre is at least ``negative_min_offset``
    (default 32 px, two map cells) from the frame centre along x or y: most show table only, a few
    show the object well off-centre, which is what makes the heat map peak on the cell over the
    object rather than on a plateau around it;
  - "hard" negatives, once the trainer hands in the current heat maps
    (:meth:`SampleGenerator.update_hard_negatives`): crops at the cells that currently score
    highest outside the centre. The controller follows the argmax of the map, so one distractor
    window that scores higher than the object ruins a replay, yet uniform sampling shows such a
    window in well under 1 % of the negatives;
  - centre crops of other demonstrations' pick steps (``negatives_from``): objects to ignore.
* Context swap (off by default): for ``context_swap_fraction`` of the samples the surroundings
  outside a random disc are replaced by a crop from elsewhere, as the table around the object,
  which turns with each rotated positive, is an easier cue for the angle than the object itself.
  On the synthetic scene it did not make the angle of a moved object better, and a small disc
  cut off what sets the object apart from a look-alike distractor, so it stays an option.
* Brightness, contrast and saturation jitter on every sample.

Every mini-batch is fresh: :meth:`SampleGenerator.generate` draws new crops from the frames in one
batched ``grid_sample`` per source frame and jitters them with one batched colour-matrix product,
so there is no Python loop over samples.

Angle labels. The crop's content is turned counter-clockwise on the displayed image by ``theta``
(the same sense as ``cv2.getRotationMatrix2D`` with a positive angle), i.e. the object appears
turned by ``theta`` relative to the demonstration, and the gripper must turn by the same angle to
meet it (see :mod:`workers.graspnet` for the convention). ``theta`` is drawn from
[-max_rotation, max_rotation] (default the full circle: objects are placed at up to +-160 deg, and
Q must recognise the object at any orientation). The label is ``Phi = clamp(theta, -pi/4, pi/4)``
as in the paper: beyond +-45 deg it saturates and tells the controller only which way to turn,
at full speed, until the object is within +-45 deg, from where the angle is read precisely; the
controller converges to the demonstrated orientation from anywhere in (-180, 180) deg, which is
why the paper limits placements to +-160 deg. With ``symmetric_gripper=True``, ``theta`` is first
wrapped to [-90, 90) deg (a parallel gripper grasps the same after a half turn), so the robot never
turns more than 90 deg; only right when the grasp is at the object's centre, because a half turn
moves an off-centre grasp point to the other side of the object.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal, NamedTuple

import cv2
import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field, field_validator
from torch.nn import functional as F

from workers.graspnet import CROP, PHI_LIMIT, STRIDE, cell_to_pixel, frame_to_tensor, map_size

LUMA = (0.299, 0.587, 0.114)
KIND_POSITIVE, KIND_NEGATIVE, KIND_OTHER_DEMO, KIND_HARD_NEGATIVE = 0, 1, 2, 3


class SampleConfig(BaseModel):
    """How samples are drawn; part of a training run's config."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    max_rotation: float = Field(math.pi, ge=0.0, le=math.pi,
                                description="positives are rotated by up to this angle either way (rad)")
    symmetric_gripper: bool = Field(False, description="wrap rotations to [-pi/2, pi/2) before "
                                    "clamping the label (grasp after a half turn)")
    symmetry: Literal["auto", 0, 1, 2, 4] = Field("auto", description="the object's rotational "
                                                  "symmetry seen from above (2: looks the same after a "
                                                  "half turn, 4: after a quarter turn, 0: at every turn, "
                                                  "a round object with no orientation to align to); "
                                                  "labels wrap modulo a turn over this (0: all zero). "
                                                  "auto: measured on the hover frame (object_symmetry)")
    positive_fraction: float = Field(0.5, gt=0.0, lt=1.0, description="share of positives per batch")
    other_demo_fraction: float = Field(0.25, ge=0.0, le=1.0, description="share of the negatives "
                                       "taken from other demonstrations' frames, when there are any")
    positive_shift: float = Field(4.0, ge=0.0, le=32.0, description="positives' centres move up to "
                                  "this many pixels either way (the map has a cell every 16 px)")
    negative_min_offset: float = Field(32.0, ge=16.0, le=512.0, description="a negative's centre is "
                                       "at least this many pixels (two map cells) from the frame "
                                       "centre along x or y")
    hard_negative_fraction: float = Field(0.25, ge=0.0, le=1.0, description="share of the hover "
                                          "frames' negatives drawn where the current heat map of "
                                          "the hover frame is high (once the trainer supplies it)")
    context_swap_fraction: float = Field(0.0, ge=0.0, le=1.0, description="share of the samples "
                                         "whose surroundings, outside a disc of context_radius, are "
                                         "replaced by a crop from elsewhere in the frame (off by "
                                         "default: it cuts off the parts of an object that set it "
                                         "apart from look-alikes)")
    context_radius: tuple[float, float] = Field((24.0, 64.0), description="the kept disc's radius "
                                                "is drawn from this range (px)")
    brightness: float = Field(0.25, ge=0.0, lt=1.0, description="brightness factor in 1 +- this")
    contrast: float = Field(0.25, ge=0.0, lt=1.0, description="contrast factor in 1 +- this")
    saturation: float = Field(0.25, ge=0.0, le=1.0, description="saturation factor in 1 +- this")


    @field_validator("context_radius")
    @classmethod
    def _radius_range(cls, value: tuple[float, float]) -> tuple[float, float]:
        low, high = value
        if not 8.0 <= low <= high <= CROP / math.sqrt(2):
            raise ValueError(f"need 8 <= low <= high <= {CROP / math.sqrt(2):.1f}, got {value}")
        return value


class Samples(NamedTuple):
    images: torch.Tensor     # N x 3 x 128 x 128 float in [0, 1]
    quality: torch.Tensor    # N, 1.0 for positives, 0.0 for negatives
    angle: torch.Tensor      # N, Phi label in [-pi/4, pi/4] (0 for negatives: masked out)
    positive: torch.Tensor   # N bool
    rotation: torch.Tensor   # N, theta actually applied (rad)
    centre: torch.Tensor     # N x 2, crop centre (x, y) in its source frame's pixels
    kind: torch.Tensor       # N long: KIND_POSITIVE, KIND_NEGATIVE, KIND_OTHER_DEMO, KIND_HARD_NEGATIVE
    source: torch.Tensor     # N long: index into hover frames, then negatives_from
    swapped: torch.Tensor    # N bool: surroundings replaced (context swap)


def angle_label(theta: torch.Tensor, symmetric_gripper: bool = False, symmetry: int = 1) -> torch.Tensor:
    """The Phi label for a crop rotated by ``theta``: wrapped to [-pi, pi) (or [-pi/2, pi/2) for a
    symmetric gripper or an object that looks the same after a half turn, [-pi/4, pi/4) after a
    quarter turn), then clamped to [-pi/4, pi/4]; 0 for a round object (``symmetry`` 0), which
    looks the same at every turn."""
    if symmetry == 0:
        return torch.zeros_like(theta)
    order = max(symmetry, 2 if symmetric_gripper else 1)
    period = 2 * math.pi / order
    wrapped = theta - period * torch.floor((theta + period / 2) / period)
    return wrapped.clamp(-PHI_LIMIT, PHI_LIMIT)


def _as_frame(frame: np.ndarray, what: str) -> torch.Tensor:
    try:
        return frame_to_tensor(frame)
    except ValueError as exc:
        raise ValueError(f"{what}: {exc}") from None


SYMMETRY_RADIUS = 56
"""px: the disc around the hover frame's centre compared with itself turned (the object)."""
SYMMETRY_SEARCH = 12
"""px around the frame's centre searched for the object's centre of rotation."""
SYMMETRY_THRESHOLD = 0.9
"""Normalised correlation of the disc with its turned self above which the turn is a symmetry."""


def rotation_similarity(frame: np.ndarray, angle_deg: float, radius: int = SYMMETRY_RADIUS,
                        search: int = SYMMETRY_SEARCH) -> float:
    """Normalised correlation (1: identical) of the disc of ``radius`` px near the centre of an
    RGB frame with the same disc turned by ``angle_deg``, the best over centres within ``search``
    px of the frame's (the object is rarely centred to the pixel: the camera looks at the table
    from the side of the hand, so a tall object sits a little off the centre)."""
    height, width = frame.shape[:2]
    cx, cy = width // 2, height // 2
    radius = min(radius, min(cx, cy, width - cx, height - cy) - search - 2)  # small frame, small disc
    if radius < 8:
        return -1.0
    half = radius + search + 2
    gray = cv2.cvtColor(np.ascontiguousarray(frame[cy - half:cy + half, cx - half:cx + half]),
                        cv2.COLOR_RGB2GRAY).astype(np.float32)
    gray = cv2.GaussianBlur(gray, (0, 0), 2.0)  # sensor noise is no part of the object's shape
    size = gray.shape[1], gray.shape[0]
    ys, xs = np.mgrid[:size[1], :size[0]]
    best = -1.0
    for dy in range(-search, search + 1, 4):
        for dx in range(-search, search + 1, 4):
            centre = (half + dx, half + dy)
            turned = cv2.warpAffine(gray, cv2.getRotationMatrix2D(centre, angle_deg, 1.0), size,
                                    flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
            disc = (xs - centre[0]) ** 2 + (ys - centre[1]) ** 2 <= radius ** 2
            a, b = gray[disc] - gray[disc].mean(), turned[disc] - turned[disc].mean()
            denom = float(np.sqrt((a * a).sum() * (b * b).sum()))
            best = max(best, float((a * b).sum() / denom) if denom > 0 else 1.0)
    return best


ROUND_TURNS_DEG = (25.0, 45.0)
"""Turns that no polygon-like part (a square's, a hexagon's) survives: an object that looks the
same after both is round."""
ROUND_IOU = 0.88
"""The object's silhouette overlaps itself turned by each of ``ROUND_TURNS_DEG`` at least this
much (intersection over union) if it is round: a square's overlaps itself turned 45 deg by 0.71,
a 2:1 bar's by less."""
ROUND_APPEARANCE = 0.8
"""And its look (the disc's correlation with itself turned) at least this much: a round part
with an oriented print on it is not round."""


def object_silhouette(frame: np.ndarray, radius: int = 110,
                      colour_distance: float = 45.0) -> np.ndarray | None:
    """A mask of the object at the centre of a hover frame: the connected region nearest the
    centre whose colour differs from the table's (the median colour of a ring around the disc
    of ``radius`` px); ``None`` if there is none, or it touches the disc's edge (the object is
    larger than the view of it)."""
    height, width = frame.shape[:2]
    cy, cx = height // 2, width // 2
    outer = min(radius + 30, cx, cy) - 1
    if outer <= radius:
        return None
    ys, xs = np.mgrid[:height, :width]
    distance = np.hypot(xs - cx, ys - cy)
    table = np.median(frame[(distance > radius) & (distance < outer)].astype(np.float32), axis=0)
    differs = ((np.linalg.norm(frame.astype(np.float32) - table, axis=2) > colour_distance)
               & (distance < radius))
    mask = cv2.morphologyEx(differs.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, np.ones((7, 7), np.uint8))
    count, labels, stats, centroids = cv2.connectedComponentsWithStats(mask)
    if count < 2:
        return None
    nearest = 1 + int(np.argmin(np.hypot(centroids[1:, 0] - cx, centroids[1:, 1] - cy)))
    region = labels == nearest
    if stats[nearest, cv2.CC_STAT_AREA] < 50 or (region & (distance > radius - 3)).any():
        return None
    return cv2.morphologyEx(region.astype(np.uint8), cv2.MORPH_CLOSE,
                            np.ones((9, 9), np.uint8))  # fill holes' rims


def silhouette_overlap(mask: np.ndarray, angle_deg: float) -> float:
    """Intersection over union of a filled silhouette with itself turned about its centroid."""
    filled = np.zeros_like(mask)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    cv2.drawContours(filled, contours, -1, 1, thickness=-1)  # a ring's hole is part of its outline
    moments = cv2.moments(filled, binaryImage=True)
    centre = (moments["m10"] / moments["m00"], moments["m01"] / moments["m00"])
    turned = cv2.warpAffine(filled, cv2.getRotationMatrix2D(centre, angle_deg, 1.0), filled.shape[::-1],
                            flags=cv2.INTER_NEAREST)
    union = np.count_nonzero(filled | turned)
    return np.count_nonzero(filled & turned) / union if union else 0.0


def is_round(frame: np.ndarray) -> bool:
    """Whether the object at the centre of a hover frame looks the same at every turn: its
    silhouette (not the table's grain around it, nor the perspective that shifts its top against
    its base) overlaps itself turned, and so does its look."""
    mask = object_silhouette(frame)
    if mask is None:
        return False
    return all(silhouette_overlap(mask, turn) >= ROUND_IOU
               and rotation_similarity(frame, turn) >= ROUND_APPEARANCE for turn in ROUND_TURNS_DEG)


def object_symmetry(frame: np.ndarray, threshold: float = SYMMETRY_THRESHOLD) -> int:
    """The rotational symmetry of the object at the centre of a hover frame: 0 if it looks the
    same at every turn (a can, a ring: no orientation to align to; :func:`is_round`), 4 if after a
    quarter turn (a
    square brick), 2 after a half turn (a bar), else 1. Where an object looks the same at two
    angles, the network cannot tell them apart, and labels that differ for the same picture only
    teach it an average of them. The whole disc is compared, so a strongly textured table around
    a small object reads as no symmetry (1: the labels of the paper, the safe side); configure
    ``symmetry`` then."""
    if is_round(frame):
        return 0
    if rotation_similarity(frame, 180) < threshold:
        return 1
    return 4 if rotation_similarity(frame, 90) >= threshold else 2


def _frames(frames) -> list[np.ndarray]:
    if isinstance(frames, np.ndarray) and frames.ndim == 3:
        return [frames]
    return list(frames)


_BASE = (torch.arange(CROP, dtype=torch.float32) * 2 + 1) / CROP - 1  # pixel centres in [-1, 1]
_RADIUS = torch.hypot(_BASE.view(1, CROP), _BASE.view(CROP, 1)) * (CROP / 2)  # px from the centre
_FEATHER = 8.0  # px over which a context swap blends
# Sources are padded once by reflection, by more than a rotated window centred inside the frame
# reaches beyond it (63.5 * (sqrt 2 - 1) px), so ``grid_sample`` runs with the cheaper "border"
# padding (a quarter faster than its "reflection", which gives the same pixels).
_PAD = 40


def _symmetric_pad(image: torch.Tensor, pad: int) -> torch.Tensor:
    """Pad N x C x H x W by mirroring about the outer pixel edges (edge pixels repeated, as
    ``grid_sample``'s "reflection" with ``align_corners=False``); needs ``pad <= H, W``."""
    image = torch.cat([image[:, :, :pad].flip(2), image, image[:, :, -pad:].flip(2)], 2)
    return torch.cat([image[:, :, :, :pad].flip(3), image, image[:, :, :, -pad:].flip(3)], 3)


def window_theta(centre: torch.Tensor, rotation: torch.Tensor, width, height) -> torch.Tensor:
    """``affine_grid`` matrices (N x 2 x 3, ``align_corners=False``) for 128x128 windows centred
    at ``centre`` (N x 2, pixel centres at integer coordinates) of a ``width`` x ``height`` image
    and turned by ``rotation`` (N, rad): output (u, v) around the window's centre samples the image
    at centre + R(theta) (u, v), which turns the content counter-clockwise on screen (y down) by
    theta: a crop the network reads as turned by theta."""
    n = len(centre)
    cos, sin = torch.cos(rotation), torch.sin(rotation)
    theta = torch.empty(n, 2, 3)
    theta[:, 0, 0] = CROP * cos / width
    theta[:, 0, 1] = -CROP * sin / width
    theta[:, 0, 2] = (2 * centre[:, 0] + 1) / width - 1
    theta[:, 1, 0] = CROP * sin / height
    theta[:, 1, 1] = CROP * cos / height
    theta[:, 1, 2] = (2 * centre[:, 1] + 1) / height - 1
    return theta


def _affine_grid(theta: torch.Tensor) -> torch.Tensor:
    """``F.affine_grid(theta, (N, 3, 128, 128), align_corners=False)`` as two broadcast sums, which
    is about twice as fast as its batched matrix product on 3-vectors."""
    n = len(theta)
    grid = torch.empty(n, CROP, CROP, 2)
    xs, ys = _BASE.view(1, 1, CROP), _BASE.view(1, CROP, 1)
    for k in range(2):
        a, b, c = (theta[:, k, j].view(n, 1, 1) for j in range(3))
        torch.add(a * xs + c, b * ys, out=grid[..., k])
    return grid



def rotated_windows(frame: torch.Tensor, centre: torch.Tensor, rotation: torch.Tensor) -> torch.Tensor:
    """128x128 windows of one frame (1 x 3 x H x W float), centred at ``centre`` (N x 2) and turned
    by ``rotation`` (N) as the samples are (:func:`window_theta`), the frame continued by mirroring
    beyond its edges: N x 3 x 128 x 128."""
    padded = _symmetric_pad(frame, _PAD)
    height, width = padded.shape[2:]
    grid = _affine_grid(window_theta(centre + _PAD, rotation, width, height))
    return F.grid_sample(padded.expand(len(centre), -1, -1, -1), grid, mode="bilinear",
                         padding_mode="border", align_corners=False)

class SampleGenerator:
    """Draws labelled, augmented crops from a step's hover frames.

    ``hover_frames``: the step's hover frame, then its extra examples (RGB uint8 H x W x 3, the
    object centred). ``negatives_from``: hover frames of other demonstrations' pick steps.
    """

    def __init__(self, hover_frames: Sequence[np.ndarray] | np.ndarray,
                 negatives_from: Sequence[np.ndarray] = (), config: SampleConfig | None = None) -> None:
        self.config = config or SampleConfig()
        hover = _frames(hover_frames)
        others = _frames(negatives_from)
        if not hover:
            raise ValueError("hover_frames: need at least one hover frame")
        self.sources = [_as_frame(f, f"hover_frames[{i}]") for i, f in enumerate(hover)] + \
                       [_as_frame(f, f"negatives_from[{i}]") for i, f in enumerate(others)]
        self.hover_count = len(hover)
        symmetry = self.config.symmetry
        self.symmetry = object_symmetry(hover[0]) if symmetry == "auto" else int(symmetry)
        """The object's rotational symmetry the angle labels assume (measured or configured)."""
        self.other_count = len(others)
        self.sizes = torch.tensor([[s.shape[3], s.shape[2]] for s in self.sources], dtype=torch.float32)
        self._padded = [_symmetric_pad(s, _PAD) for s in self.sources]
        self.hard_negative_maps: list[torch.Tensor | None] | None = None
        # context-swap backgrounds come from a whole crop away from the object where there is room
        room = min(max(w - CROP, h - CROP) / 2 for w, h in self.sizes[:self.hover_count].tolist())
        self.background_offset = max(self.config.negative_min_offset, min(float(CROP), room))
        d = self.config.negative_min_offset
        for i in range(self.hover_count):
            w, h = self.sizes[i].tolist()
            if (w - CROP) / 2 < d and (h - CROP) / 2 < d:
                raise ValueError(f"hover_frames[{i}]: a {int(w)}x{int(h)} frame leaves no room for "
                                 f"negatives {d:g} px from its centre (negative_min_offset)")

    def update_hard_negatives(self, q_maps: Sequence[np.ndarray | torch.Tensor]) -> None:
        """Hand in the current model's Q map of every hover frame (h x w each). From then on a
        ``hard_negative_fraction`` of the hover frames' negatives is drawn at cells outside the
        centre region with a probability proportional to their Q: the windows that would win the
        heat map's argmax over the object at replay (a distractor of the object's colour, the
        object seen half off-centre) are seen far more often than uniform sampling would show
        them, though they make up a tiny share of the frame."""
        if len(q_maps) != self.hover_count:
            raise ValueError(f"q_maps: expected {self.hover_count} maps, one per hover frame, got "
                             f"{len(q_maps)}")
        d = self.config.negative_min_offset
        maps: list[torch.Tensor | None] = []
        for i, q in enumerate(q_maps):
            q = torch.as_tensor(np.asarray(q, dtype=np.float32)).squeeze()
            w, h = self.sizes[i].tolist()
            if tuple(q.shape) != map_size(int(h), int(w)):
                raise ValueError(f"q_maps[{i}]: shape {tuple(q.shape)} is not the {map_size(int(h), int(w))} "
                                 f"map of a {int(w)}x{int(h)} frame")
            rows, cols = torch.meshgrid(torch.arange(q.shape[0]), torch.arange(q.shape[1]), indexing="ij")
            x, y = cell_to_pixel(rows.float(), cols.float())
            eligible = torch.maximum((x - (w - 1) / 2).abs(), (y - (h - 1) / 2).abs()) >= d
            if not eligible.any():
                maps.append(None)
                continue
            # mostly in proportion to Q, a tenth spread evenly (a flat map of zeros is still usable)
            q = q.clamp(0, 1) * eligible
            weight = 0.1 * eligible / eligible.sum() + (0.9 * q / q.sum() if q.sum() > 0
                                                        else 0.9 * eligible / eligible.sum())
            maps.append(weight.flatten())
        self.hard_negative_maps = maps

    def _hard_negative_centres(self, source: torch.Tensor, g: torch.Generator) -> torch.Tensor:
        """Cells drawn from the hard-negative maps, moved by up to half a cell; a move that would
        bring the centre into the centre region is mirrored."""
        result = torch.empty(len(source), 2)
        for index in torch.unique(source).tolist():
            rows = (source == index).nonzero().squeeze(1)
            weights = self.hard_negative_maps[index]
            w, h = self.sizes[index].tolist()
            map_w = map_size(int(h), int(w))[1]
            cell = torch.multinomial(weights, len(rows), replacement=True, generator=g)
            x, y = cell_to_pixel((cell // map_w).float(), (cell % map_w).float())
            result[rows] = torch.stack([x, y], 1)
        centre = (self.sizes[source] - 1) / 2
        shift = (torch.rand(len(source), 2, generator=g) * 2 - 1) * (STRIDE / 2)
        moved = result + shift
        d = self.config.negative_min_offset
        inside = ((moved - centre).abs() < d).all(1)
        if inside.any():
            # mirror the shift on the axis along which the cell itself lies outside the region
            away = torch.sign(result - centre)
            axis = (result - centre).abs().argmax(1)
            fixed = shift.clone()
            pick = torch.arange(len(source))
            fixed[pick, axis] = shift[pick, axis].abs() * away[pick, axis]
            moved[inside] = result[inside] + fixed[inside]
        half = (CROP - 1) / 2
        return torch.minimum(torch.maximum(moved, torch.full_like(moved, half)),
                             self.sizes[source] - 1 - half)

    # -- drawing sample parameters --------------------------------------------------------

    def _uniform(self, n: int, low: float, high: float, g: torch.Generator) -> torch.Tensor:
        return torch.rand(n, generator=g) * (high - low) + low

    def _negative_centres(self, source: torch.Tensor, g: torch.Generator,
                          min_offset: float | None = None) -> torch.Tensor:
        """Uniform over the positions of a whole 128 window in the frame, outside the box of
        half-width ``min_offset`` (default ``negative_min_offset``) around the centre (rejection
        sampling, vectorised)."""
        n = len(source)
        half = (CROP - 1) / 2
        size = self.sizes[source]                        # n x 2 (w, h)
        centre = (size - 1) / 2
        result = torch.empty(n, 2)
        todo = torch.arange(n)
        d = self.config.negative_min_offset if min_offset is None else min_offset
        while len(todo):
            low, span = half, size[todo] - 1 - 2 * half  # window centres in [63.5, side - 64.5]
            xy = low + torch.rand(len(todo), 2, generator=g) * span
            outside = ((xy - centre[todo]).abs() >= d).any(1)
            result[todo[outside]] = xy[outside]
            todo = todo[~outside]
        return result

    def _parameters(self, n: int, n_positive: int, g: torch.Generator):
        c = self.config
        n_negative = n - n_positive
        n_other = int(round(n_negative * c.other_demo_fraction)) if self.other_count else 0
        n_self = n_negative - n_other
        n_hard = int(round(n_self * c.hard_negative_fraction)) if self.hard_negative_maps else 0
        kind = torch.cat([torch.full((n_positive,), KIND_POSITIVE),
                          torch.full((n_self - n_hard,), KIND_NEGATIVE),
                          torch.full((n_hard,), KIND_HARD_NEGATIVE),
                          torch.full((n_other,), KIND_OTHER_DEMO)]).long()
        source = torch.cat([
            torch.randint(self.hover_count, (n_positive + n_self,), generator=g),
            self.hover_count + torch.randint(max(self.other_count, 1), (n_other,), generator=g),
        ])
        hard = kind == KIND_HARD_NEGATIVE
        if hard.any():
            # frames whose map is all centre region (None) fall back to uniform negatives
            usable = torch.tensor([self.hard_negative_maps[int(i)] is not None for i in source[hard]])
            kind[hard.nonzero().squeeze(1)[~usable]] = KIND_NEGATIVE
            hard = kind == KIND_HARD_NEGATIVE
        size = self.sizes[source]
        centre = (size - 1) / 2 + (torch.rand(n, 2, generator=g) * 2 - 1) * c.positive_shift
        negative = kind == KIND_NEGATIVE
        if negative.any():
            centre[negative] = self._negative_centres(source[negative], g)
        if hard.any():
            centre[hard] = self._hard_negative_centres(source[hard], g)
        rotation = self._uniform(n, -math.pi, math.pi, g)
        rotation[:n_positive] = self._uniform(n_positive, -c.max_rotation, c.max_rotation, g)
        return kind, source, centre, rotation

    # -- rendering ----------------------------------------------------------------------

    def _crops(self, source: torch.Tensor, centre: torch.Tensor, rotation: torch.Tensor) -> torch.Tensor:
        """Rotated crops, one ``affine_grid`` + ``grid_sample`` per source frame."""
        n = len(source)
        w, h = (self.sizes[source] + 2 * _PAD).unbind(1)
        theta = window_theta(centre + _PAD, rotation, w, h)
        images = None
        for index in torch.unique(source).tolist():
            rows = (source == index).nonzero().squeeze(1)
            grid = _affine_grid(theta[rows])
            image = self._padded[index]
            crops = F.grid_sample(image.expand(len(rows), -1, -1, -1), grid, mode="bilinear",
                                  padding_mode="border", align_corners=False)
            if len(rows) == n:
                return crops
            if images is None:
                images = torch.empty(n, 3, CROP, CROP)
            images[rows] = crops
        return images

    def _swap_context(self, images: torch.Tensor, kind: torch.Tensor, centre: torch.Tensor,
                      source: torch.Tensor, g: torch.Generator) -> torch.Tensor:
        """Replace the surroundings of a share of the samples by those of crops from far from the
        centre. A positive's surroundings turn with it, so without this the table texture around
        the object is the easiest cue for the angle (and for Q), and neither carries over to a
        spot on the table the object was moved to. Negatives get the same treatment, so the soft
        seam is no cue either. The new surroundings are the batch's own far negatives (already
        rendered, so this costs no sampling); in place; returns the mask of samples changed."""
        n = len(images)
        swapped = torch.rand(n, generator=g) < self.config.context_swap_fraction
        rows = swapped.nonzero().squeeze(1)
        if not len(rows):
            return swapped
        size = self.sizes[source]
        offset = (centre - (size - 1) / 2).abs().max(1).values
        donors = ((kind == KIND_NEGATIVE) & (offset >= self.background_offset)).nonzero().squeeze(1)
        if len(donors):
            background = images[donors[torch.randint(len(donors), (len(rows),), generator=g)]]
        else:  # a batch without far negatives: render some
            where = torch.randint(self.hover_count, (len(rows),), generator=g)
            background = self._crops(where, self._negative_centres(where, g, self.background_offset),
                                     (torch.rand(len(rows), generator=g) * 2 - 1) * math.pi)
        low, high = self.config.context_radius
        radius = low + torch.rand(len(rows), generator=g) * (high - low)
        keep = ((radius.view(-1, 1, 1, 1) - _RADIUS) / _FEATHER + 0.5).clamp_(0.0, 1.0)
        images[rows] = torch.lerp(background, images[rows], keep)
        return swapped

    def jitter(self, images: torch.Tensor, g: torch.Generator) -> torch.Tensor:
        """Brightness, contrast and saturation jitter as one per-sample 3x3 colour matrix plus
        offset (all three are linear in the pixel values), then clipping."""
        c = self.config
        n = len(images)
        b = 1 + (torch.rand(n, generator=g) * 2 - 1) * c.brightness
        k = 1 + (torch.rand(n, generator=g) * 2 - 1) * c.contrast
        s = 1 + (torch.rand(n, generator=g) * 2 - 1) * c.saturation
        luma = torch.tensor(LUMA)
        # saturation: gray + s (x - gray); contrast: around the crop's mean gray; brightness: scale
        matrix = (s.view(n, 1, 1) * torch.eye(3) + (1 - s).view(n, 1, 1) * luma.view(1, 1, 3))
        matrix = matrix * (b * k).view(n, 1, 1)
        mean_gray = (images[:, :, ::8, ::8].mean((2, 3)) * luma).sum(1)   # a sparse grid is plenty
        offset = (b * (1 - k) * mean_gray).view(n, 1, 1)
        jittered = torch.bmm(matrix, images.reshape(n, 3, -1)).add_(offset)
        return jittered.view_as(images).clamp_(0.0, 1.0)

    def generate(self, n: int, generator: torch.Generator, n_positive: int | None = None,
                 jitter: bool = True) -> Samples:
        """``n`` fresh samples (``n_positive`` of them positive; default ``positive_fraction``)."""
        if n < 1:
            raise ValueError(f"n: need at least one sample, got {n}")
        if n_positive is None:
            n_positive = min(n, max(1, int(round(n * self.config.positive_fraction)))) if n > 1 else 1
        kind, source, centre, rotation = self._parameters(n, n_positive, generator)
        images = self._crops(source, centre, rotation)
        swapped = self._swap_context(images, kind, centre, source, generator)
        if jitter:
            images = self.jitter(images, generator)
        positive = kind == KIND_POSITIVE
        label = torch.where(positive, angle_label(rotation, self.config.symmetric_gripper, self.symmetry),
                            torch.zeros(n))
        return Samples(images, positive.float(), label, positive, rotation, centre, kind, source, swapped)


# --- the paper's Figure 4 -----------------------------------------------------------------

_BORDER = {KIND_POSITIVE: (40, 200, 40), KIND_NEGATIVE: (220, 40, 40), KIND_OTHER_DEMO: (240, 150, 0),
           KIND_HARD_NEGATIVE: (200, 40, 200)}


def _tiles(samples: Samples, columns: int, gap: int) -> np.ndarray:
    images = (samples.images.permute(0, 2, 3, 1).clamp(0, 1) * 255).round().to(torch.uint8).numpy()
    rows = max(1, math.ceil(len(images) / columns))
    tile = CROP + 2 * gap
    canvas = np.full((rows * tile, columns * tile, 3), 255, np.uint8)
    for i, image in enumerate(images):
        r, col = divmod(i, columns)
        y, x = r * tile, col * tile
        canvas[y:y + tile, x:x + tile] = _BORDER[int(samples.kind[i])]
        canvas[y + gap:y + gap + CROP, x + gap:x + gap + CROP] = image
        if samples.positive[i]:
            # the angle label as a tick through the centre, counter-clockwise on screen
            phi = float(samples.angle[i])
            dx, dy = 40 * math.cos(phi), -40 * math.sin(phi)
            cx, cy = x + gap + CROP / 2, y + gap + CROP / 2
            cv2.line(canvas, (int(cx - dx), int(cy - dy)), (int(cx + dx), int(cy + dy)), (255, 255, 0), 2)
    return canvas


def preview_grid(generator: SampleGenerator, n: int = 8, seed: int = 0, columns: int = 8,
                 gap: int = 3) -> np.ndarray:
    """An RGB uint8 image of ``n`` positives (green border, yellow tick = angle label) above
    ``n`` negatives (red border; orange: centre crops of other demonstrations; magenta: drawn from
    the heat map's false maxima)."""
    if n < 1:
        raise ValueError(f"n: need at least one sample per kind, got {n}")
    g = torch.Generator().manual_seed(seed)
    samples = generator.generate(2 * n, g, n_positive=n)
    positives = Samples(*(t[:n] for t in samples))
    negatives = Samples(*(t[n:] for t in samples))
    top, bottom = _tiles(positives, columns, gap), _tiles(negatives, columns, gap)
    spacer = np.full((2 * gap, top.shape[1], 3), 255, np.uint8)
    return np.concatenate([top, spacer, bottom])
