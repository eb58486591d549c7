"""forcefield_client: the Python client of the forcefield service (docs/python_client.md).

Pure Python (NumPy, pyzmq). The planes of docs/protocol.md:

* ingest — depth frames, encode_frame() / Client.send_frame();
* control — JSON requests, Client.status(), save(), reset(), stop(), set_force_params(),
  register_set(), unregister_set();
* real-time — shared memory, RealtimeSet.write_pose(), read_latest(), wait_result().

Frames and units follow the names: T_A_B maps frame B to frame A, p_L is a point in the link
frame L, *_m metres, *_ns nanoseconds of CLOCK_MONOTONIC, forces in 1/m.
"""

from ._layout import (ENCODING_16UC1, ENCODING_32FC1, FRAME_HEADER_BYTES, RESULT_FLAG_MAP_CHANGED,
                      RESULT_FLAG_POSE_INVALID)
from .client import Client, ProtocolError, ServiceError
from .endpoints import Endpoints, default_endpoints, runtime_dir
from .frame import decode_frame_header, encode_frame
from .realtime import (RealtimeSet, Result, SegmentLayoutError, SetGoneError, doorbell_mode,
                       realtime_supported)
from .transforms import matrix_from_tq, quaternion_from_rotation

# force_status bits of Result.status (docs/forces.md, "Status bits").
STATUS_OK = 1
STATUS_OUTSIDE_VOLUME = 2
STATUS_INSUFFICIENTLY_OBSERVED = 4
STATUS_INSIDE_OBJECT = 8
STATUS_ZERO_GRADIENT = 16
STATUS_DISTANCE_FALLBACK = 32

__version__ = "0.1.0"

__all__ = [
    "Client", "ServiceError", "ProtocolError", "Endpoints", "default_endpoints", "runtime_dir",
    "encode_frame", "decode_frame_header", "RealtimeSet", "Result", "SegmentLayoutError", "SetGoneError",
    "doorbell_mode", "realtime_supported", "matrix_from_tq", "quaternion_from_rotation",
    "ENCODING_16UC1", "ENCODING_32FC1", "FRAME_HEADER_BYTES", "RESULT_FLAG_POSE_INVALID",
    "RESULT_FLAG_MAP_CHANGED", "STATUS_OK", "STATUS_OUTSIDE_VOLUME", "STATUS_INSUFFICIENTLY_OBSERVED",
    "STATUS_INSIDE_OBJECT", "STATUS_ZERO_GRADIENT", "STATUS_DISTANCE_FALLBACK",
]
