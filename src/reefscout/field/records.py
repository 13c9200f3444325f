"""Posed frames whose pixels are read and decoded only when asked for.

A survey's readers (:class:`~reefscout.field.bags.BagSource`,
:class:`~reefscout.field.navcsv.NavFolderSource`) first place every image: its stamp, its pose
interpolated from the navigation, its depth image matched by stamp.  That needs no pixel.
:meth:`records` yields these as :class:`FrameRecord`\\ s, and decoding (JPEG, depth,
undistortion, z to range, the :class:`~reefscout.frame.Frame` checks: ~13 ms for a 1280 x 960
frame, beside ~1 ms to place it) happens in :meth:`FrameRecord.frame`.  So a pass that needs
only poses (the survey's extent, resuming past frames already mapped, choosing frames by
where they were taken) costs what reading the bag costs, and iterating the source itself
(``for frame in source``) still yields decoded frames.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from ..camera import CameraIntrinsics, Pose
from ..frame import Frame

__all__ = ["FrameRecord", "UndecodableMessage"]


class UndecodableMessage(Exception):
    """A record's payload could not be deserialised; the readers count it and skip it."""


@dataclass(frozen=True, eq=False)
class FrameRecord:
    """One placed image of a survey.

    timestamp_s : seconds since the source's first frame
    pose : camera -> world :class:`~reefscout.camera.Pose` at the image's stamp
    intrinsics : the camera's (undistorted) intrinsics, or ``None`` where only the decoded
        image's size gives them (no ``CameraInfo`` and a ``hfov_deg`` pinhole)
    name : where it came from (``"topic @ stamp"`` or the image file's name)

    A bag's record holds the first bytes of its image and depth messages and where the rest
    lies, read again (and decompressed) by :meth:`frame` (``reefscout.field.payload``), or,
    where rosbags had to read them (a bag laid out as ``bag_direct`` does not read), the
    messages as read (a 1280 x 960 frame with 32FC1 depth: ~5 MB); a folder's holds only its
    file names.
    """

    timestamp_s: float
    pose: Pose
    intrinsics: CameraIntrinsics | None
    name: str
    _decode: Callable[[], Frame] = field(repr=False)

    def frame(self) -> Frame:
        """Read and decode the pixels: the :class:`~reefscout.frame.Frame` iterating the
        source gives.  Raises what decoding raises (a corrupt or unsupported payload)."""
        return self._decode()
