//! A small parser for ROS 2 `.msg` definitions: fields (type, name, default), constants and
//! arrays. It exists so that tests can check every Rust message mirror against its `.msg` text,
//! and so that tools can list a definition's dependencies the way rosbag2 does.

use std::collections::BTreeSet;
use std::fmt;

/// The primitive types of the `.msg` language (ROS 2 `rosidl`).
pub const PRIMITIVES: [&str; 17] = [
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string", "wstring", "time", "duration",
];

/// How a field repeats.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Array {
    /// A single value.
    No,
    /// `T[N]`: exactly N values, no length on the wire.
    Fixed(usize),
    /// `T[]`: a sequence of any length.
    Unbounded,
    /// `T[<=N]`: a sequence of at most N values.
    Bounded(usize),
}

/// A field type: base type (a primitive, or `pkg/Type` resolved against the defining package)
/// and array kind. String bounds (`string<=10`) are kept in `base`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FieldType {
    /// `float64`, `string`, `std_msgs/Header`, ...
    pub base: String,
    /// Array kind.
    pub array: Array,
}

impl FieldType {
    /// Whether the base type is a message type (not a primitive).
    pub fn is_message(&self) -> bool {
        !is_primitive(&self.base)
    }
}

impl fmt::Display for FieldType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.array {
            Array::No => write!(f, "{}", self.base),
            Array::Fixed(n) => write!(f, "{}[{n}]", self.base),
            Array::Unbounded => write!(f, "{}[]", self.base),
            Array::Bounded(n) => write!(f, "{}[<={n}]", self.base),
        }
    }
}

/// One field line: `type name [default]`.
#[derive(Clone, Debug, PartialEq)]
pub struct Field {
    /// Field type.
    pub ty: FieldType,
    /// Field name.
    pub name: String,
    /// Default value text, if given.
    pub default: Option<String>,
}

/// One constant line: `type NAME=value`.
#[derive(Clone, Debug, PartialEq)]
pub struct Constant {
    /// Primitive type of the constant.
    pub ty: String,
    /// Constant name (upper case by convention).
    pub name: String,
    /// Value text.
    pub value: String,
}

/// A parsed `.msg` definition.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MsgSpec {
    /// Fields in declaration (wire) order.
    pub fields: Vec<Field>,
    /// Constants in declaration order.
    pub constants: Vec<Constant>,
}

impl MsgSpec {
    /// The message types this definition uses, as `pkg/Type`, sorted and unique (the order in
    /// which rosbag2 appends dependencies to a `ros2msg` schema).
    pub fn dependencies(&self) -> BTreeSet<String> {
        self.fields
            .iter()
            .filter(|f| f.ty.is_message())
            .map(|f| f.ty.base.clone())
            .collect()
    }
}

/// A `.msg` syntax error, with the 1-based line number.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("line {line}: {reason}: {text:?}")]
pub struct ParseError {
    /// 1-based line number.
    pub line: usize,
    /// What is wrong.
    pub reason: &'static str,
    /// The offending line.
    pub text: String,
}

/// Whether `ty` (without array suffix) is a primitive type.
pub fn is_primitive(ty: &str) -> bool {
    let base = ty.split("<=").next().unwrap_or(ty);
    PRIMITIVES.contains(&base)
}

/// Parses `text`, the `.msg` definition of a type in package `package`. Relative type names
/// (`Point`) resolve to `package/Point`; `pkg/msg/Type` is normalised to `pkg/Type`.
///
/// # Errors
/// A line that is neither blank, a comment, a field nor a constant.
pub fn parse(text: &str, package: &str) -> Result<MsgSpec, ParseError> {
    let mut spec = MsgSpec::default();
    for (i, raw) in text.lines().enumerate() {
        let err = |reason| ParseError {
            line: i + 1,
            reason,
            text: raw.to_string(),
        };
        let line = raw.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let (ty_text, rest) = line
            .split_once(char::is_whitespace)
            .ok_or_else(|| err("expected `type name`"))?;
        let rest = rest.trim_start();
        let ty = parse_type(ty_text, package).ok_or_else(|| err("bad type"))?;
        // A constant's value runs to the end of the line for strings; otherwise drop comments.
        let name_end = rest
            .find(|c: char| c.is_whitespace() || c == '=' || c == '#')
            .unwrap_or(rest.len());
        let (name, after) = rest.split_at(name_end);
        if !valid_identifier(name) {
            return Err(err("bad field name"));
        }
        let after = after.trim_start();
        if let Some(value) = after.strip_prefix('=') {
            if ty.is_message() || ty.array != Array::No {
                return Err(err("constants must have a primitive, non-array type"));
            }
            let value = if ty.base.starts_with("string") {
                value.trim()
            } else {
                strip_comment(value)
            };
            if value.is_empty() {
                return Err(err("constant without value"));
            }
            spec.constants.push(Constant {
                ty: ty.base,
                name: name.to_string(),
                value: value.to_string(),
            });
        } else {
            let default = strip_comment(after);
            spec.fields.push(Field {
                ty,
                name: name.to_string(),
                default: (!default.is_empty()).then(|| default.to_string()),
            });
        }
    }
    Ok(spec)
}

fn strip_comment(s: &str) -> &str {
    s.split('#').next().unwrap_or("").trim()
}

fn valid_identifier(s: &str) -> bool {
    let mut chars = s.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_alphabetic())
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

fn parse_type(text: &str, package: &str) -> Option<FieldType> {
    let (base, array) = match text.find('[') {
        None => (text, Array::No),
        Some(open) => {
            let inner = text[open + 1..].strip_suffix(']')?;
            let array = if inner.is_empty() {
                Array::Unbounded
            } else if let Some(n) = inner.strip_prefix("<=") {
                Array::Bounded(n.parse().ok()?)
            } else {
                Array::Fixed(inner.parse().ok()?)
            };
            (&text[..open], array)
        }
    };
    if base.is_empty() {
        return None;
    }
    let base = if is_primitive(base) {
        base.to_string()
    } else {
        let parts: Vec<&str> = base.split('/').collect();
        match parts.as_slice() {
            [ty] => format!("{package}/{ty}"),
            [pkg, ty] | [pkg, "msg", ty] => format!("{pkg}/{ty}"),
            _ => return None,
        }
    };
    Some(FieldType { base, array })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_constants_arrays_defaults() {
        let text = "# comment\n\nuint8 STATUS_OK=0 # trailing\nstring GREETING=hi # there\n\
                    std_msgs/Header header\nfloat64[36] covariance\nfloat64[] weights\n\
                    int32[<=4] few\nstring<=8 short\nPoint  position\nfloat64 w 1 # default\n";
        let spec = parse(text, "geometry_msgs").unwrap();
        assert_eq!(spec.constants.len(), 2);
        assert_eq!(spec.constants[0].value, "0");
        assert_eq!(spec.constants[1].value, "hi # there");
        let types: Vec<String> = spec.fields.iter().map(|f| f.ty.to_string()).collect();
        assert_eq!(
            types,
            [
                "std_msgs/Header",
                "float64[36]",
                "float64[]",
                "int32[<=4]",
                "string<=8",
                "geometry_msgs/Point",
                "float64"
            ]
        );
        assert_eq!(spec.fields[6].default.as_deref(), Some("1"));
        assert_eq!(
            spec.dependencies().into_iter().collect::<Vec<_>>(),
            ["geometry_msgs/Point", "std_msgs/Header"]
        );
    }

    #[test]
    fn errors_name_the_line() {
        let e = parse("float64 x\nfloat64\n", "p").unwrap_err();
        assert_eq!(e.line, 2);
        assert!(parse("float64[x] a", "p").is_err());
        assert!(parse("Foo[] BAR=1", "p").is_err());
        assert!(parse("float64 1x", "p").is_err());
    }
}
