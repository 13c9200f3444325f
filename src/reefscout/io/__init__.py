"""Reading and validating images, range maps, frames, label rasters, maps and trajectories."""

from .files import check_file, load_npz, read_json, save_npz, write_json
from .frames import FrameFolder, FrameWriter, load_frame
from .images import load_image, save_image, to_float_image
from .jpeg import EncodedJpeg, decode_jpeg, encode_jpeg
from .labels import LabelRaster, load_label_raster, taglab_class_names
from .maps import load_semantic_map, load_trajectory, save_semantic_map, save_trajectory
from .ranges import load_range, resample_range, save_range

__all__ = [
    "EncodedJpeg",
    "FrameFolder",
    "FrameWriter",
    "LabelRaster",
    "check_file",
    "decode_jpeg",
    "encode_jpeg",
    "load_frame",
    "load_image",
    "load_label_raster",
    "load_npz",
    "load_range",
    "load_semantic_map",
    "load_trajectory",
    "read_json",
    "resample_range",
    "save_image",
    "save_npz",
    "save_range",
    "save_semantic_map",
    "save_trajectory",
    "taglab_class_names",
    "to_float_image",
    "write_json",
]
