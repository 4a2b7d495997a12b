//! ROS 2 message types as Rust structs, their names, `.msg` texts and CDR bytes.
//!
//! Every type mirrors its `.msg` file field by field in the same order, so that serde's
//! derived (de)serialisation through RustDDS's CDR codec yields the bytes every other ROS 2
//! implementation puts on the wire. [`RosMessage::info`] carries the ROS name (`pkg/msg/Type`),
//! the DDS type name (`pkg::msg::dds_::Type_`), the `.msg` text and the dependencies, from which
//! [`TypeInfo::schema`] builds the `ros2msg` schema of a rosbag2 MCAP file (method §6). The field
//! list in [`TypeInfo::fields`] is derived from the Rust field types themselves; a test parses
//! every `.msg` text and compares, so the mirrors cannot drift.

mod cdr;
mod types;

use std::fmt::Debug;

use serde::{de::DeserializeOwned, Serialize};

pub use cdr::{from_cdr, to_cdr, CdrError, ENCAPSULATION_CDR_LE};
pub use types::*;

/// Static description of one message type.
#[derive(Debug)]
pub struct TypeInfo {
    /// ROS package, e.g. `nav_msgs`.
    pub package: &'static str,
    /// Type name inside the package, e.g. `Odometry`.
    pub name: &'static str,
    /// The exact text of the type's `.msg` file.
    pub definition: &'static str,
    /// `(field name, .msg type)` in wire order, derived from the Rust field types.
    pub fields: fn() -> Vec<(&'static str, String)>,
    /// The message types used by the fields (each once, in field order).
    pub dependencies: fn() -> Vec<&'static TypeInfo>,
}

impl TypeInfo {
    /// `pkg/msg/Type`: the name used by `ros2 topic`, bag metadata and MCAP schemas.
    pub fn ros_name(&self) -> String {
        format!("{}/msg/{}", self.package, self.name)
    }

    /// `pkg/Type`: the form used inside `.msg` texts and in `MSG:` schema separators.
    pub fn short_name(&self) -> String {
        format!("{}/{}", self.package, self.name)
    }

    /// `pkg::msg::dds_::Type_`: the DDS type name that rmw implementations register.
    pub fn dds_name(&self) -> String {
        format!("{}::msg::dds_::{}_", self.package, self.name)
    }

    /// The type name as ros2-client wants it.
    pub fn message_type_name(&self) -> ros2_client::MessageTypeName {
        ros2_client::MessageTypeName::new(self.package, self.name)
    }

    /// The rosbag2 `ros2msg` schema text (method §6): this type's `.msg` text, then for each
    /// dependency, depth first and each once, `"\n"` + 80 `=` + `"\nMSG: pkg/Type\n"` + its text.
    /// Dependencies of one type are visited sorted by name, as rosbag2 does.
    pub fn schema(&'static self) -> String {
        let mut out = String::from(self.definition);
        let mut seen = Vec::new();
        append_dependencies(self, &mut seen, &mut out);
        out
    }
}

fn append_dependencies(ty: &'static TypeInfo, seen: &mut Vec<&'static TypeInfo>, out: &mut String) {
    let mut deps = (ty.dependencies)();
    deps.sort_by_key(|d| (d.package, d.name));
    for dep in deps {
        if seen.iter().any(|s| std::ptr::eq(*s, dep)) {
            continue;
        }
        seen.push(dep);
        out.push('\n');
        out.push_str(&"=".repeat(80));
        out.push_str("\nMSG: ");
        out.push_str(&dep.short_name());
        out.push('\n');
        out.push_str(dep.definition);
        append_dependencies(dep, seen, out);
    }
}

/// A ROS 2 message type.
pub trait RosMessage:
    Serialize + DeserializeOwned + Clone + Debug + PartialEq + Default + Send + Sync + 'static
{
    /// Names, `.msg` text and dependencies of the type.
    fn info() -> &'static TypeInfo;
}

/// The `.msg` spelling of a Rust field type, and the message type it uses if any.
pub trait FieldKind {
    /// `float64`, `string`, `float64[36]`, `std_msgs/Header`, ...
    fn msg_type() -> String;
    /// The message type behind the field, if it is not a primitive.
    fn message() -> Option<&'static TypeInfo> {
        None
    }
}

macro_rules! primitive_kind {
    ($($rust:ty => $msg:literal),* $(,)?) => {
        $(impl FieldKind for $rust {
            fn msg_type() -> String {
                $msg.to_string()
            }
        })*
    };
}

primitive_kind! {
    bool => "bool", i8 => "int8", u8 => "uint8", i16 => "int16", u16 => "uint16",
    i32 => "int32", u32 => "uint32", i64 => "int64", u64 => "uint64",
    f32 => "float32", f64 => "float64", String => "string",
}

impl<T: FieldKind> FieldKind for Vec<T> {
    fn msg_type() -> String {
        format!("{}[]", T::msg_type())
    }
    fn message() -> Option<&'static TypeInfo> {
        T::message()
    }
}

/// Declares a message struct mirroring a `.msg` file, with its [`RosMessage`] and [`FieldKind`]
/// impls. Field order is wire order.
macro_rules! ros_message {
    (
        $(#[$meta:meta])*
        $name:ident = $pkg:literal / $ty:literal, $definition:expr;
        { $( $(#[$fmeta:meta])* $field:ident : $fty:ty ),* $(,)? }
    ) => {
        $(#[$meta])*
        #[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
        pub struct $name {
            $(
                #[doc = concat!("Field `", stringify!($field), "` of the `.msg` file.")]
                $(#[$fmeta])* pub $field: $fty,
            )*
        }

        impl $crate::msg::RosMessage for $name {
            fn info() -> &'static $crate::msg::TypeInfo {
                static INFO: $crate::msg::TypeInfo = $crate::msg::TypeInfo {
                    package: $pkg,
                    name: $ty,
                    definition: $definition,
                    fields: || vec![
                        $( (stringify!($field), <$fty as $crate::msg::FieldKind>::msg_type()), )*
                    ],
                    dependencies: || {
                        let mut deps: Vec<&'static $crate::msg::TypeInfo> = Vec::new();
                        $(
                            if let Some(d) = <$fty as $crate::msg::FieldKind>::message() {
                                if !deps.iter().any(|x| std::ptr::eq(*x, d)) {
                                    deps.push(d);
                                }
                            }
                        )*
                        deps
                    },
                };
                &INFO
            }
        }

        impl $crate::msg::FieldKind for $name {
            fn msg_type() -> String {
                concat!($pkg, "/", $ty).to_string()
            }
            fn message() -> Option<&'static $crate::msg::TypeInfo> {
                Some(<$name as $crate::msg::RosMessage>::info())
            }
        }
    };
}
pub(crate) use ros_message;

/// Every message type of this crate, for tests and tools that iterate over them.
pub fn all_types() -> Vec<&'static TypeInfo> {
    vec![
        Time::info(),
        Header::info(),
        Float64::info(),
        Point::info(),
        Quaternion::info(),
        Pose::info(),
        PoseWithCovariance::info(),
        PoseStamped::info(),
        Vector3::info(),
        Twist::info(),
        TwistWithCovariance::info(),
        Wrench::info(),
        WrenchStamped::info(),
        Odometry::info(),
        Clock::info(),
        PhState::info(),
        FlowCommand::info(),
        SolverStats::info(),
        LinearState::info(),
        InputVector::info(),
        ReferenceVector::info(),
        ConstraintStats::info(),
    ]
}

#[cfg(test)]
mod tests;
