//! ROS 2 message types Funnel reads and writes, their `ros2msg` schema texts as rosbag2
//! stores them, and CDR encoding through the `cdr` crate.

use serde::{de::DeserializeOwned, Deserialize, Serialize};

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    pub fn from_nanos(ns: u64) -> Self {
        Time {
            sec: (ns / 1_000_000_000) as i32,
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }
    pub fn as_nanos(&self) -> i128 {
        self.sec as i128 * 1_000_000_000 + self.nanosec as i128
    }
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct JointState {
    pub header: Header,
    pub name: Vec<String>,
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
    pub effort: Vec<f64>,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Image {
    pub header: Header,
    pub height: u32,
    pub width: u32,
    pub encoding: String,
    pub is_bigendian: u8,
    pub step: u32,
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CompressedImage {
    pub header: Header,
    pub format: String,
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RegionOfInterest {
    pub x_offset: u32,
    pub y_offset: u32,
    pub height: u32,
    pub width: u32,
    pub do_rectify: bool,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CameraInfo {
    pub header: Header,
    pub height: u32,
    pub width: u32,
    pub distortion_model: String,
    pub d: Vec<f64>,
    pub k: [f64; 9],
    pub r: [f64; 9],
    pub p: [f64; 12],
    pub binning_x: u32,
    pub binning_y: u32,
    pub roi: RegionOfInterest,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    pub translation: Vector3,
    pub rotation: Quaternion,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TransformStamped {
    pub header: Header,
    pub child_frame_id: String,
    pub transform: Transform,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TFMessage {
    pub transforms: Vec<TransformStamped>,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RosString {
    pub data: String,
}

/// The header that Image and CompressedImage (and most stamped messages) start with:
/// decoding only it reads a frame's stamp without copying its pixels.
#[derive(Debug, Clone, Deserialize)]
pub struct HeaderOnly {
    pub header: Header,
}

/// Decode a CDR payload (4-byte encapsulation header first), naming the type on failure.
pub fn decode<T: DeserializeOwned>(data: &[u8], type_name: &str) -> Result<T, String> {
    if data.len() < 4 {
        return Err(format!(
            "{type_name}: payload of {} bytes is shorter than the CDR header",
            data.len()
        ));
    }
    // Representation ids 0x0000/0x0001 are plain CDR big/little endian; others (XCDR2,
    // PL_CDR) are not what rosbag2 writes for these types.
    if data[0] != 0 || data[1] > 1 {
        return Err(format!(
            "{type_name}: CDR encapsulation {:02x}{:02x} is not plain CDR",
            data[0], data[1]
        ));
    }
    // cdr-encoding checks every declared length against the bytes that remain before
    // taking it; the `cdr` crate allocates a declared length first (up to 4 GiB).
    let body = &data[4..];
    let decoded = if data[1] == 1 {
        cdr_encoding::from_bytes::<T, byteorder::LittleEndian>(body)
    } else {
        cdr_encoding::from_bytes::<T, byteorder::BigEndian>(body)
    };
    decoded
        .map(|(m, _)| m)
        .map_err(|e| format!("{type_name}: CDR does not decode: {e}"))
}

/// Encode little-endian CDR, as rosbag2 records it.
pub fn encode<T: Serialize>(msg: &T) -> Vec<u8> {
    cdr::serialize::<_, _, cdr::CdrLe>(msg, cdr::Infinite)
        .expect("CDR encoding of an in-memory message")
}

const SEP: &str =
    "================================================================================";

const TIME: &str = "int32 sec\nuint32 nanosec\n";
const HEADER: &str = "builtin_interfaces/Time stamp\nstring frame_id\n";

fn with_deps(main: &str, deps: &[(&str, &str)]) -> String {
    let mut s = main.to_string();
    for (name, body) in deps {
        s.push_str(SEP);
        s.push_str("\nMSG: ");
        s.push_str(name);
        s.push('\n');
        s.push_str(body);
    }
    s
}

/// The ROS 2 schema names Funnel understands, with their `ros2msg` definitions.
pub fn schema_text(name: &str) -> Option<String> {
    let header_deps = [
        ("std_msgs/Header", HEADER),
        ("builtin_interfaces/Time", TIME),
    ];
    Some(match name {
        JOINT_STATE => with_deps(
            "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n",
            &header_deps,
        ),
        IMAGE => with_deps(
            "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\nuint8[] data\n",
            &header_deps,
        ),
        COMPRESSED_IMAGE => with_deps(
            "std_msgs/Header header\nstring format\nuint8[] data\n",
            &header_deps,
        ),
        CAMERA_INFO => with_deps(
            "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\nfloat64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\nuint32 binning_y\nsensor_msgs/RegionOfInterest roi\n",
            &[
                ("std_msgs/Header", HEADER),
                ("builtin_interfaces/Time", TIME),
                (
                    "sensor_msgs/RegionOfInterest",
                    "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n",
                ),
            ],
        ),
        TF_MESSAGE => with_deps(
            "geometry_msgs/TransformStamped[] transforms\n",
            &[
                (
                    "geometry_msgs/TransformStamped",
                    "std_msgs/Header header\nstring child_frame_id\nTransform transform\n",
                ),
                ("std_msgs/Header", HEADER),
                ("builtin_interfaces/Time", TIME),
                ("geometry_msgs/Transform", "Vector3 translation\nQuaternion rotation\n"),
                ("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z\n"),
                (
                    "geometry_msgs/Quaternion",
                    "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
                ),
            ],
        ),
        STRING => "string data\n".to_string(),
        _ => return None,
    })
}

pub const JOINT_STATE: &str = "sensor_msgs/msg/JointState";
pub const IMAGE: &str = "sensor_msgs/msg/Image";
pub const COMPRESSED_IMAGE: &str = "sensor_msgs/msg/CompressedImage";
pub const CAMERA_INFO: &str = "sensor_msgs/msg/CameraInfo";
pub const TF_MESSAGE: &str = "tf2_msgs/msg/TFMessage";
pub const STRING: &str = "std_msgs/msg/String";

/// ROS 1-style and ROS 2-style spellings both occur (`sensor_msgs/JointState`).
pub fn normalise_type_name(name: &str) -> String {
    let parts: Vec<&str> = name.split('/').collect();
    match parts.as_slice() {
        [pkg, ty] => format!("{pkg}/msg/{ty}"),
        _ => name.to_string(),
    }
}
