"""The ROS 2 message definitions the export writes, as MCAP ``ros2msg`` schemas.

The texts are those of ROS 2 Humble's ``common_interfaces`` (comments and default values left out),
each type's dependencies appended after it as ``rosbag2`` does (a line of 80 ``=``, ``MSG: pkg/Type``).
No ROS install is needed: the schema travels in the file and every reader decodes from it.
"""

from __future__ import annotations

__all__ = ["DEFINITIONS", "schema_name", "schema_text"]

#: ``pkg/Type`` -> its field lines. Non-primitive fields are written fully qualified.
DEFINITIONS: dict[str, str] = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id",
    "std_msgs/UInt64": "uint64 data",
    "std_msgs/MultiArrayDimension": "string label\nuint32 size\nuint32 stride",
    "std_msgs/MultiArrayLayout": "std_msgs/MultiArrayDimension[] dim\nuint32 data_offset",
    "std_msgs/Float64MultiArray": "std_msgs/MultiArrayLayout layout\nfloat64[] data",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/Quaternion": "float64 x\nfloat64 y\nfloat64 z\nfloat64 w",
    "geometry_msgs/Pose": "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation",
    "geometry_msgs/PoseStamped": "std_msgs/Header header\ngeometry_msgs/Pose pose",
    "geometry_msgs/PointStamped": "std_msgs/Header header\ngeometry_msgs/Point point",
    "geometry_msgs/Vector3Stamped": "std_msgs/Header header\ngeometry_msgs/Vector3 vector",
    "geometry_msgs/PoseWithCovariance": "geometry_msgs/Pose pose\nfloat64[36] covariance",
    "geometry_msgs/Twist": "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular",
    "geometry_msgs/TwistWithCovariance": "geometry_msgs/Twist twist\nfloat64[36] covariance",
    "geometry_msgs/Wrench": "geometry_msgs/Vector3 force\ngeometry_msgs/Vector3 torque",
    "geometry_msgs/WrenchStamped": "std_msgs/Header header\ngeometry_msgs/Wrench wrench",
    "geometry_msgs/Transform": "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation",
    "geometry_msgs/TransformStamped": "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform",
    "tf2_msgs/TFMessage": "geometry_msgs/TransformStamped[] transforms",
    "nav_msgs/Odometry": ("std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\n"
                          "geometry_msgs/TwistWithCovariance twist"),
    "rosgraph_msgs/Clock": "builtin_interfaces/Time clock",
}

_RULE = "=" * 80


def _deps(name: str) -> list[str]:
    """The non-primitive types ``name`` uses, depth first, each once."""
    out: list[str] = []

    def visit(t: str) -> None:
        for line in DEFINITIONS[t].splitlines():
            ftype = line.split()[0].split("[")[0]
            if "/" in ftype and ftype not in out:
                out.append(ftype)
                visit(ftype)

    visit(name)
    return out


def schema_text(name: str) -> str:
    """The ``ros2msg`` schema of ``pkg/Type``: its definition, then each dependency's."""
    parts = [DEFINITIONS[name]]
    parts += [f"{_RULE}\nMSG: {dep}\n{DEFINITIONS[dep]}" for dep in _deps(name)]
    return "\n".join(parts) + "\n"


def schema_name(name: str) -> str:
    """``geometry_msgs/PoseStamped`` -> ``geometry_msgs/msg/PoseStamped`` (the schema record's name)."""
    pkg, typ = name.split("/")
    return f"{pkg}/msg/{typ}"
