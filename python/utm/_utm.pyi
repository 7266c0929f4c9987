"""Type stubs of the Rust extension module utm._utm (re-exported by the utm package)."""

import os
from typing import Iterator, List, Optional, Union, overload

import numpy as np
import numpy.typing as npt

__version__: str

class UtmError(Exception):
    """An error of the utm library; its message names what is wrong."""

class Detection:
    """One detection in the input image's pixels."""

    @property
    def x1(self) -> float: ...
    @property
    def y1(self) -> float: ...
    @property
    def x2(self) -> float: ...
    @property
    def y2(self) -> float: ...
    @property
    def score(self) -> float: ...
    @property
    def class_id(self) -> int: ...
    @property
    def name(self) -> str: ...

class Detections:
    """What one detection call found: the detections, highest score first (the object iterates,
    indexes and measures as their list), and for UTM the maps as (C, h, w) float32 arrays."""

    @property
    def detections(self) -> List[Detection]: ...
    @property
    def thermal_variance(self) -> Optional[npt.NDArray[np.float32]]:
        """The thermal branch's unbiased variance over the MC passes (zeros with mc=False)."""
    @property
    def radar_variance(self) -> Optional[npt.NDArray[np.float32]]:
        """The radar branch's unbiased variance over the MC passes (zeros with mc=False)."""
    @property
    def thermal_mean(self) -> Optional[npt.NDArray[np.float32]]: ...
    @property
    def radar_mean(self) -> Optional[npt.NDArray[np.float32]]: ...
    @property
    def fused(self) -> Optional[npt.NDArray[np.float32]]: ...
    def __len__(self) -> int: ...
    def __iter__(self) -> Iterator[Detection]: ...
    @overload
    def __getitem__(self, index: int) -> Detection: ...
    @overload
    def __getitem__(self, index: slice) -> List[Detection]: ...

_Path = Union[str, "os.PathLike[str]"]

class Detector:
    """A loaded checkpoint bound to a device. Calls from several threads take turns; a frame runs
    with the GIL released."""

    def __init__(self, weights: Optional[_Path] = None, device: str = "auto", threads: Optional[int] = None) -> None:
        """Load `weights` (a safetensors or PyTorch `.pt` checkpoint, told apart by content; None:
        the shipped UTM checkpoint) on `device`: "cpu" (the fast CPU backend), "reference" (the
        CPU reference, readable and slow), "gpu", or "auto" (a hardware GPU when there is one,
        else the fast CPU backend). The CPU backends run on `threads` threads (None:
        `UTM_THREADS`, else every core the process may use)."""
    def detect(
        self,
        image: Union[_Path, npt.NDArray[np.uint8]],
        *,
        conf: float = 0.25,
        iou: float = 0.45,
        max_det: int = 300,
        size: Optional[int] = None,
        mc: bool = False,
        samples: Optional[int] = None,
        seed: int = 0,
        precision: str = "f32",
    ) -> Detections:
        """Detect in a picture: a path (PNG, JPEG, TIFF) or an (H, W, 3) uint8 array; pseudo-RGB
        (R radar depth, G = B thermal) for UTM, any photo for plain YOLOv5. `size`: the letterbox
        size (None: the checkpoint's training size); `mc`: test-time MC dropout with `samples`
        passes (None: the checkpoint's dropout_T) seeded by `seed`; `precision`: "f32" or "f16"
        (GPU storage)."""
    def detect_sensors(
        self,
        thermal: Union[npt.NDArray[np.uint8], npt.NDArray[np.uint16]],
        points: Optional[Union[npt.NDArray[np.float32], npt.NDArray[np.float64]]],
        calib: Union[dict, _Path],
        *,
        conf: float = 0.25,
        iou: float = 0.45,
        max_det: int = 300,
        size: Optional[int] = None,
        mc: bool = False,
        samples: Optional[int] = None,
        seed: int = 0,
        precision: str = "f32",
    ) -> Detections:
        """Detect on raw sensor data with a UTM checkpoint: an (H, W) uint8 or uint16 thermal
        frame, an (N, 3) array of radar points (x, y, z in metres, the radar's frame; None: an
        empty radar channel) and the calibration (a dict of its JSON fields, or a path to it).
        A thermal-only checkpoint (TOD, a plain YOLOv5) given points (not None, not empty) warns
        (UserWarning) that it ignores them, and a calibration whose max_range is not the
        checkpoint's (Detector.max_range) warns that its depths are on another scale."""
    def detect_thermal(
        self,
        thermal: Union[npt.NDArray[np.uint8], npt.NDArray[np.uint16], _Path],
        *,
        palette: str = "auto",
        conf: float = 0.25,
        iou: float = 0.45,
        max_det: int = 300,
        size: Optional[int] = None,
        mc: bool = False,
        samples: Optional[int] = None,
        seed: int = 0,
        precision: str = "f32",
    ) -> Detections:
        """Detect on a thermal frame alone, with an empty radar channel (what UTM sees when the
        radar returns nothing): a path, an (H, W) uint8 or uint16 array, or an (H, W, 3) uint8
        picture in a false-colour palette (`palette`: "auto", "white-hot", "black-hot",
        "spectra" or "iron")."""
    @property
    def is_utm(self) -> bool: ...
    @property
    def backend(self) -> str: ...
    @property
    def names(self) -> List[str]: ...
    @property
    def default_size(self) -> int: ...
    @property
    def max_range(self) -> Optional[float]:
        """The calibration max_range (metres read as a full radar channel) the checkpoint's radar
        channel was trained with, or None; detect_sensors warns when a calibration says another."""
    @property
    def notice(self) -> Optional[str]: ...
