"""LensDistortion: a pinhole render turned into what a distorting lens delivers.

The renderer (Drake's RgbdSensor) images an ideal pinhole camera; a real endoscope's lens
bends rays (OpenCV's k1, k2, p1, p2, k3: analysis/camera/lens.py). Each output pixel takes
the pinhole image's value where the ideal ray of that distorted pixel lands (cv2.remap with
a map computed once: bilinear for colour, nearest for render labels, which must stay whole
labels). The pinhole render is larger than the output by `margin` (`render_margin`: a
barrel lens sees beyond the pinhole's field of the same K), so every output pixel shows
the scene; a render of only the output's size would give black corners, which no real lens
delivers and which noise and blur then turn into spurious image regions.

Input port:  image (ImageRgba8U, or ImageLabel16I with `labels`), the pinhole render of
             (width_px + left + right) x (height_px + top + bottom).
Output port: image, same type, width_px x height_px.
"""

import functools

import cv2
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageLabel16I, ImageRgba8U

from dwellcam.analysis.camera.lens import distortion_maps


@functools.cache
def _maps(width_px: int, height_px: int, K: tuple, distortion: tuple, margin: tuple):
    return distortion_maps(
        width_px, height_px, K=np.array(K).reshape(3, 3), distortion=distortion, margin=margin
    )


class LensDistortion(LeafSystem):
    def __init__(
        self,
        *,
        width_px: int,
        height_px: int,
        K: np.ndarray,
        distortion,
        labels: bool = False,
        margin: tuple[int, int, int, int] = (0, 0, 0, 0),
    ):
        """K: the distorted image's intrinsics (Drake's pixel convention); margin: (left,
        top, right, bottom) px of the pinhole render beyond the output image."""
        super().__init__()
        key = tuple(float(v) for v in np.asarray(K, dtype=float).ravel())
        left, top, right, bottom = (int(v) for v in margin)
        self._maps = _maps(
            width_px, height_px, key, tuple(float(v) for v in distortion), (left, top)
        )
        self._labels = labels
        image_type = ImageLabel16I if labels else ImageRgba8U
        self._input = self.DeclareAbstractInputPort(
            "image",
            AbstractValue.Make(image_type(width_px + left + right, height_px + top + bottom)),
        )
        self.DeclareAbstractOutputPort(
            "image", lambda: AbstractValue.Make(image_type(width_px, height_px)), self._calc
        )

    def _calc(self, context, output) -> None:
        source = np.asarray(self._input.Eval(context).data)
        interpolation = cv2.INTER_NEAREST if self._labels else cv2.INTER_LINEAR
        border = 0 if self._labels else (0, 0, 0, 255)
        warped = cv2.remap(
            source,
            *self._maps,
            interpolation=interpolation,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=border,
        )
        out = output.get_mutable_value().mutable_data
        out[:] = warped.reshape(out.shape)
