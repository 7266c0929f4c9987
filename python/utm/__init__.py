"""utm: UTM thermal + mmWave radar human detection with uncertainty (EWSN'23), and plain YOLOv5.

    import utm
    det = utm.Detector()                      # the shipped UTM checkpoint, device="auto"
    for d in det.detect("frame.png"):         # a pseudo-RGB frame: R radar depth, G = B thermal
        print(d.name, d.score, d.x1, d.y1, d.x2, d.y2)

The engine is Rust (the same library as the `utm` command line and the C ABI); see the project's
README for the model, the devices and the file formats.
"""

import os as _os

# Mesa's Vulkan device-selection layer connects to Wayland while listing devices and prints
# "XDG_RUNTIME_DIR is invalid" on headless machines; it only reorders devices (wgpu picks its own),
# so it is switched off where no desktop session is visible, as the utm command line does.
if not any(k in _os.environ for k in ("XDG_RUNTIME_DIR", "WAYLAND_DISPLAY", "NODEVICE_SELECT")):
    _os.environ["NODEVICE_SELECT"] = "1"

from ._utm import Detection, Detections, Detector, UtmError, __version__

__all__ = ["Detection", "Detections", "Detector", "UtmError", "__version__"]
