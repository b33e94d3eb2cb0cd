"""A GenICam camera through ``harvesters``, behind the ``Camera`` Protocol.

Configuration on open (each feature only where the camera has it; the ones
missing are listed in ``missing_features`` and logged):

- ``ExposureAuto``, ``GainAuto`` = Off, ``Gain`` = 0, ``GammaEnable`` = False
  (or ``Gamma`` = 1): the sensor's response stays linear and fixed;
- ``PixelFormat``: the first of ``PIXEL_FORMATS`` the camera offers (Bayer 16
  bit first: 12- or 14-bit data left-aligned in 16 bits is shifted down by
  ``16 - bits``);
- ``TriggerMode`` = On, ``TriggerSource`` = Software: one frame per capture.

``set_exposure`` writes ``ExposureTime`` in microseconds; the first frame
after an exposure change is discarded (many sensors deliver one frame exposed
with the old value). Bayer images are binned per 2 x 2 cell (R, mean of the
two G, B) into an RGB image of half the size: no interpolation, so no bias of
a region's mean. A fetch timeout is a ``DeviceTimeout``; an incomplete buffer
a ``DroppedFrame``.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from robogonio.config import HardwareConfig
from robogonio.rig.protocols import DeviceTimeout, DroppedFrame, Frame

__all__ = ["EXPOSURE_END_MARGIN_S", "PIXEL_FORMATS", "GenICamCamera", "bin_bayer"]

log = logging.getLogger(__name__)

#: Beyond its exposure time, how long a triggered exposure is given to end before the
#: scene may change (the trigger's latency), s.
EXPOSURE_END_MARGIN_S = 0.002

#: Preferred pixel formats, best first: (name, bits per sample container, Bayer pattern).
PIXEL_FORMATS = (
    ("BayerRG16", 16, "RG"),
    ("BayerGB16", 16, "GB"),
    ("BayerGR16", 16, "GR"),
    ("BayerBG16", 16, "BG"),
    ("BayerRG12", 16, "RG"),
    ("RGB16", 16, None),
    ("Mono16", 16, None),
    ("BayerRG8", 8, "RG"),
    ("RGB8", 8, None),
    ("RGBa8", 8, None),
    ("Mono8", 8, None),
)


def bin_bayer(raw, pattern: str = "RG") -> np.ndarray:
    """(h, w) Bayer mosaic to (h/2, w/2, 3) RGB by 2 x 2 binning: R, mean of the two G, B."""
    raw = np.asarray(raw)
    h, w = raw.shape[0] // 2 * 2, raw.shape[1] // 2 * 2
    cells = {
        "RG": ((0, 0), (0, 1), (1, 0), (1, 1)),
        "GR": ((0, 1), (0, 0), (1, 1), (1, 0)),
        "GB": ((1, 0), (0, 0), (1, 1), (0, 1)),
        "BG": ((1, 1), (0, 1), (1, 0), (0, 0)),
    }
    if pattern not in cells:
        raise ValueError(f"Bayer pattern must be one of {sorted(cells)}, got {pattern!r}")
    r, g1, g2, b = ((raw[i:h:2, j:w:2]).astype(np.float64) for i, j in cells[pattern])
    return np.stack([r, (g1 + g2) / 2.0, b], axis=-1)


class GenICamCamera:
    """A linear machine-vision camera over GenTL.

    Parameters
    ----------
    cti : str
        Path of the vendor's GenTL producer (``.cti``).
    serial : str, optional
        Serial number of the camera to open (default: the first found).
    bits : int
        Significant bits of the sensor data (14 on the Grasshopper3 9.1 MP).
    black_level_dn : float
        Black level of the output, DN (after the shift).
    timeout_s : float
        Fetch timeout beyond the exposure time.
    harvester : optional
        A ``harvesters.core.Harvester``-like object (tests); default a new one.
    sleep : callable
        ``sleep(seconds)``: how ``trigger`` waits for the end of the exposure.
    """

    def __init__(
        self,
        cti: str,
        serial: str | None = None,
        bits: int = HardwareConfig.camera_bits,
        black_level_dn: float = HardwareConfig.camera_black_level_dn,
        timeout_s: float = 5.0,
        harvester=None,
        sleep=time.sleep,
    ):
        if harvester is None:
            from harvesters.core import Harvester

            harvester = Harvester()
        self.h = harvester
        self.h.add_file(str(cti))
        self.h.update()
        if not self.h.device_info_list:
            raise DeviceTimeout(f"no camera found through {cti}")
        self.ia = self.h.create({"serial_number": serial} if serial else 0)
        self.timeout_s = float(timeout_s)
        self._black = float(black_level_dn)
        self.missing_features: list[str] = []
        self.sleep = sleep
        self.pixel_format, container, self.pattern = self._configure()
        # Software-triggered: an exposure starts at ``trigger`` and nowhere else, so the
        # scene may change once it has ended. Free-running, a frame may be exposed any time.
        self.triggered = "TriggerMode" not in self.missing_features and hasattr(
            self.ia.remote_device.node_map, "TriggerSoftware"
        )
        self.bits = min(int(bits), container)
        self._shift = container - self.bits
        nm = self.ia.remote_device.node_map
        w, h = int(nm.Width.value), int(nm.Height.value)
        self._shape = (h // 2, w // 2) if self.pattern else (h, w)
        self.exposure_s = None
        self._discard = True
        self.ia.start()

    # configuration ------------------------------------------------------------------

    def _set(self, name, value) -> bool:
        nm = self.ia.remote_device.node_map
        if not hasattr(nm, name):
            self.missing_features.append(name)
            return False
        getattr(nm, name).value = value
        return True

    def _configure(self):
        nm = self.ia.remote_device.node_map
        for name, value in (("ExposureAuto", "Off"), ("GainAuto", "Off"), ("Gain", 0.0)):
            self._set(name, value)
        if not self._set("GammaEnable", False):
            self.missing_features.pop()
            self._set("Gamma", 1.0)
        offered = list(getattr(nm.PixelFormat, "symbolics", [nm.PixelFormat.value]))
        chosen = next((f for f in PIXEL_FORMATS if f[0] in offered), None)
        if chosen is None:
            raise ValueError(f"the camera offers no linear pixel format robogonio reads: {offered}")
        nm.PixelFormat.value = chosen[0]
        if self._set("TriggerMode", "On"):
            self._set("TriggerSource", "Software")
        if self.missing_features:
            log.warning("camera lacks the features %s", ", ".join(self.missing_features))
        return chosen

    # Protocol -----------------------------------------------------------------------

    @property
    def shape(self) -> tuple[int, int]:
        """The image size ``(h, w)``, px."""
        return self._shape

    @property
    def black_level_dn(self) -> float:
        """DN the sensor adds to every pixel."""
        return self._black

    @property
    def saturation(self) -> float:
        """DN at and above which a pixel is clipped."""
        return float(2**self.bits - 1)

    def set_exposure(self, exposure_s: float) -> None:
        """Set the exposure time, s (the camera's own limits apply)."""
        if not 1e-6 <= exposure_s <= 60.0:
            raise ValueError(f"exposure must be in [1 us, 60 s], got {exposure_s}")
        node = getattr(self.ia.remote_device.node_map, "ExposureTime", None)
        lo, hi = getattr(node, "min", None), getattr(node, "max", None)
        if lo is not None and hi is not None and not lo <= exposure_s * 1e6 <= hi:
            raise ValueError(
                f"exposure {exposure_s:g} s is outside the camera's range "
                f"[{lo * 1e-6:g}, {hi * 1e-6:g}] s: narrow the exposure policy"
            )
        if exposure_s != self.exposure_s:
            self._set("ExposureTime", float(exposure_s) * 1e6)
            self.exposure_s = float(exposure_s)
            self._discard = True

    def trigger(self) -> None:
        """Start one exposure; triggered, return once it has ended (its exposure time and
        ``EXPOSURE_END_MARGIN_S``), while the frame reads out.
        """
        if self._discard:
            self._grab()  # exposed with the previous setting
            self._discard = False
        self._software_trigger()
        if self.triggered:
            self.sleep(float(self.exposure_s or 0.0) + EXPOSURE_END_MARGIN_S)

    def fetch(self) -> Frame:
        """The frame of the last ``trigger``; ``DroppedFrame`` if none or an incomplete one
        arrives.
        """
        img, meta = self._fetch()
        return Frame(
            image=img,
            exposure_s=float(self.exposure_s or 0.0),
            black_level_dn=self.black_level_dn,
            saturation=self.saturation,
            meta=meta,
        )

    def capture(self) -> Frame:
        """One frame: ``trigger``, then ``fetch``."""
        self.trigger()
        return self.fetch()

    def close(self) -> None:
        """Stop the acquisition and release the camera."""
        self.ia.stop()
        self.ia.destroy()
        self.h.reset()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # frames -------------------------------------------------------------------------

    def _software_trigger(self) -> None:
        nm = self.ia.remote_device.node_map
        if hasattr(nm, "TriggerSoftware"):
            nm.TriggerSoftware.execute()

    def _grab(self):
        self._software_trigger()
        return self._fetch()

    def _fetch(self):
        wait = self.timeout_s + float(self.exposure_s or 0.0)  # a long exposure is no fault
        try:
            buf_ctx = self.ia.fetch(timeout=wait)
        except Exception as exc:  # harvesters raises its own timeout types
            raise DeviceTimeout(f"camera: no frame within {wait:g} s ({exc})") from exc
        with buf_ctx as buf:
            c = buf.payload.components[0]
            h, w = int(c.height), int(c.width)
            data = np.array(c.data, copy=True)
            meta = {"timestamp": getattr(buf, "timestamp", None), "format": str(c.data_format)}
        if data.size < h * w:
            raise DroppedFrame(f"camera: incomplete frame ({data.size} of {h * w} samples)")
        return self._to_rgb(data, h, w), meta

    def _to_rgb(self, data, h, w) -> np.ndarray:
        ch = data.size // (h * w)
        x = data.reshape(h, w, ch) if ch > 1 else data.reshape(h, w)
        if self._shift:
            x = x >> self._shift
        if self.pattern:
            rgb = bin_bayer(x, self.pattern)
        elif ch == 1:
            rgb = np.repeat(x[..., None], 3, axis=-1)
        else:
            rgb = x[..., :3]
        return np.round(rgb).astype(np.uint16)
