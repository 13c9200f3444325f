"""Field data in and out: ROS bags and image folders with navigation become posed frames;
maps, plans and missions go out as GeoTIFF, GeoJSON, MCAP (Foxglove) and vehicle missions."""

from .bag_writer import write_bag
from .bags import BagSource, ReadReport
from .camera_model import CameraModel, load_camera_file
from .geo import GeoFrame
from .poses import PoseTrack
from .records import FrameRecord
from .sources import open_survey

__all__ = ["BagSource", "CameraModel", "FrameRecord", "GeoFrame", "PoseTrack", "ReadReport",
           "load_camera_file", "open_survey", "write_bag"]
