//! The `rcl_interfaces` parameter services of a node, as rclcpp offers them: `~/list_parameters`,
//! `~/describe_parameters`, `~/get_parameters`, `~/get_parameter_types`, `~/set_parameters` and
//! `~/set_parameters_atomically` (DDS topics `rq/<node>/get_parametersRequest` /
//! `rr/<node>/get_parametersReply` …, types `rcl_interfaces::srv::dds_::GetParameters_Request_`
//! …).
//!
//! ros2-client's own parameter services describe every parameter as "(description missing)",
//! never read-only and without ranges, and apply an atomic set one parameter at a time; the
//! nodes turn them off ([`crate::node::RosNode`]) and serve these instead: a
//! [`ParameterTable`] of declarations (type, description, read-only with the reason, range) and
//! values, and a [`SetHandler`] that the node gives every accepted set to, all of its
//! parameters at once, before any value is stored.
//!
//! Request/reply mappings: a ROS 2 client on CycloneDDS (`rmw_cyclonedds`) puts a 16-byte
//! request header (client GUID half, sequence number) in front of the request; one on Fast DDS
//! (`rmw_fastrtps`) sends the bare request and relates the reply through the RTPS
//! related-sample-identity. Each service therefore has two ros2-client servers on its topics,
//! one per mapping, and a request is answered by the one whose mapping the client's vendor uses:
//! the first two bytes of a DDSI GUID prefix are the vendor id (CycloneDDS `01.10`; Fast DDS
//! `01.0f`, RustDDS and the others take the Fast DDS mapping). The other server's decoding of the
//! same request is dropped, so every request gets exactly one answer.
//!
//! Rules applied to every set before the node sees it (the reason names the parameter):
//! undeclared → refused; read-only → refused with the declaration's reason; a value of another
//! type → refused (an integer for a double, an integer list for a double list convert, as on the
//! command line); outside the declared range → refused (ranges apply to every element of a
//! list); `NOT_SET` → refused (parameters cannot be undeclared).

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use ros2_client::parameters::{raw, ParameterValue};
use ros2_client::qos::{Durability, History, QosProfile, Reliability, WhenFull};
use ros2_client::rcl_interfaces as rcl;
use ros2_client::{Message, Name, RmwRequestId, Server, ServiceMapping, ServiceTypeName};

use crate::args::ParamValue;
use crate::node::{NodeError, RosNode};

/// A parameter's type (`rcl_interfaces/msg/ParameterType`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// `PARAMETER_BOOL`.
    Bool,
    /// `PARAMETER_INTEGER`.
    Integer,
    /// `PARAMETER_DOUBLE`.
    Double,
    /// `PARAMETER_STRING`.
    String,
    /// `PARAMETER_BOOL_ARRAY`.
    BoolArray,
    /// `PARAMETER_INTEGER_ARRAY`.
    IntegerArray,
    /// `PARAMETER_DOUBLE_ARRAY`.
    DoubleArray,
    /// `PARAMETER_STRING_ARRAY`.
    StringArray,
}

impl Kind {
    /// The `ParameterType` code.
    pub fn code(self) -> u8 {
        match self {
            Self::Bool => raw::ParameterType::BOOL,
            Self::Integer => raw::ParameterType::INTEGER,
            Self::Double => raw::ParameterType::DOUBLE,
            Self::String => raw::ParameterType::STRING,
            Self::BoolArray => raw::ParameterType::BOOL_ARRAY,
            Self::IntegerArray => raw::ParameterType::INTEGER_ARRAY,
            Self::DoubleArray => raw::ParameterType::DOUBLE_ARRAY,
            Self::StringArray => raw::ParameterType::STRING_ARRAY,
        }
    }

    /// `bool`, `integer`, `double array` …
    pub fn name(self) -> &'static str {
        match self {
            Self::Bool => "bool",
            Self::Integer => "integer",
            Self::Double => "double",
            Self::String => "string",
            Self::BoolArray => "bool array",
            Self::IntegerArray => "integer array",
            Self::DoubleArray => "double array",
            Self::StringArray => "string array",
        }
    }
}

/// The type name of a value, for reasons.
pub fn value_type_name(v: &ParameterValue) -> &'static str {
    match v {
        ParameterValue::NotSet => "not set",
        ParameterValue::Boolean(_) => "bool",
        ParameterValue::Integer(_) => "integer",
        ParameterValue::Double(_) => "double",
        ParameterValue::String(_) => "string",
        ParameterValue::ByteArray(_) => "byte array",
        ParameterValue::BooleanArray(_) => "bool array",
        ParameterValue::IntegerArray(_) => "integer array",
        ParameterValue::DoubleArray(_) => "double array",
        ParameterValue::StringArray(_) => "string array",
    }
}

/// A command-line value as a parameter value.
pub fn from_arg(v: &ParamValue) -> ParameterValue {
    match v {
        ParamValue::Bool(b) => ParameterValue::Boolean(*b),
        ParamValue::Integer(i) => ParameterValue::Integer(*i),
        ParamValue::Double(d) => ParameterValue::Double(*d),
        ParamValue::String(s) => ParameterValue::String(s.clone()),
        ParamValue::BoolArray(v) => ParameterValue::BooleanArray(v.clone()),
        ParamValue::IntegerArray(v) => ParameterValue::IntegerArray(v.clone()),
        ParamValue::DoubleArray(v) => ParameterValue::DoubleArray(v.clone()),
        ParamValue::StringArray(v) => ParameterValue::StringArray(v.clone()),
    }
}

/// A parameter value as a command-line value (`None` for `NOT_SET` and byte arrays).
pub fn to_arg(v: &ParameterValue) -> Option<ParamValue> {
    Some(match v {
        ParameterValue::Boolean(b) => ParamValue::Bool(*b),
        ParameterValue::Integer(i) => ParamValue::Integer(*i),
        ParameterValue::Double(d) => ParamValue::Double(*d),
        ParameterValue::String(s) => ParamValue::String(s.clone()),
        ParameterValue::BooleanArray(v) => ParamValue::BoolArray(v.clone()),
        ParameterValue::IntegerArray(v) => ParamValue::IntegerArray(v.clone()),
        ParameterValue::DoubleArray(v) => ParamValue::DoubleArray(v.clone()),
        ParameterValue::StringArray(v) => ParamValue::StringArray(v.clone()),
        ParameterValue::NotSet | ParameterValue::ByteArray(_) => return None,
    })
}

/// A declared numeric range (`integer_range` / `floating_point_range`, inclusive).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Range {
    /// None declared.
    None,
    /// `from ≤ v ≤ to` (`step` 0: any integer; else `v = from + k·step` or `v = to`).
    Integer {
        /// Lowest.
        from: i64,
        /// Highest.
        to: i64,
        /// Step (0: none).
        step: i64,
    },
    /// `from ≤ v ≤ to`.
    Double {
        /// Lowest.
        from: f64,
        /// Highest.
        to: f64,
    },
}

/// One declared parameter.
#[derive(Clone, Debug, PartialEq)]
pub struct Declaration {
    /// Dotted name (`controller.output_weights`).
    pub name: String,
    /// Its type.
    pub kind: Kind,
    /// What it means (the descriptor's `description`).
    pub description: String,
    /// Rules a range cannot say (`additional_constraints`), e.g. list lengths.
    pub constraints: String,
    /// `Some(why)`: read-only (it cannot change while the node runs), and why.
    pub read_only: Option<String>,
    /// Its numeric range.
    pub range: Range,
}

impl Declaration {
    /// A parameter of `kind` that may be set at run time.
    pub fn new(name: &str, kind: Kind, description: &str) -> Self {
        Self {
            name: name.into(),
            kind,
            description: description.into(),
            constraints: String::new(),
            read_only: None,
            range: Range::None,
        }
    }

    /// Read-only, for the reason `why`.
    #[must_use]
    pub fn read_only(mut self, why: &str) -> Self {
        self.read_only = Some(why.into());
        self
    }

    /// With additional constraints in words.
    #[must_use]
    pub fn constraints(mut self, text: &str) -> Self {
        self.constraints = text.into();
        self
    }

    /// With a range.
    #[must_use]
    pub fn range(mut self, range: Range) -> Self {
        self.range = range;
        self
    }

    fn descriptor(&self) -> raw::ParameterDescriptor {
        let (integer_range, floating_point_range) = match self.range {
            Range::None => (vec![], vec![]),
            Range::Integer { from, to, step } => (
                vec![raw::IntegerRange {
                    from_value: from,
                    to_value: to,
                    step,
                }],
                vec![],
            ),
            Range::Double { from, to } => (
                vec![],
                vec![raw::FloatingPointRange {
                    from_value: from,
                    to_value: to,
                    step: 0.0,
                }],
            ),
        };
        let mut constraints = self.constraints.clone();
        if let Some(why) = &self.read_only {
            if !constraints.is_empty() {
                constraints.push_str("; ");
            }
            constraints.push_str("read-only: ");
            constraints.push_str(why);
        }
        raw::ParameterDescriptor {
            name: self.name.clone(),
            r#type: self.kind.code(),
            description: self.description.clone(),
            additional_constraints: constraints,
            read_only: self.read_only.is_some(),
            dynamic_typing: false,
            floating_point_range,
            integer_range,
        }
    }

    /// `value` converted to this parameter's type (integer → double, integer list → double list)
    /// and checked against its range; the error names the parameter.
    ///
    /// # Errors
    /// Another type, or a number outside the range.
    pub fn coerce(&self, value: &ParameterValue) -> Result<ParameterValue, String> {
        let v = match (self.kind, value) {
            (Kind::Double, ParameterValue::Integer(i)) => ParameterValue::Double(*i as f64),
            (Kind::DoubleArray, ParameterValue::IntegerArray(v)) => {
                ParameterValue::DoubleArray(v.iter().map(|i| *i as f64).collect())
            }
            (Kind::Bool, ParameterValue::Boolean(_))
            | (Kind::Integer, ParameterValue::Integer(_))
            | (Kind::Double, ParameterValue::Double(_))
            | (Kind::String, ParameterValue::String(_))
            | (Kind::BoolArray, ParameterValue::BooleanArray(_))
            | (Kind::IntegerArray, ParameterValue::IntegerArray(_))
            | (Kind::DoubleArray, ParameterValue::DoubleArray(_))
            | (Kind::StringArray, ParameterValue::StringArray(_)) => value.clone(),
            _ => {
                return Err(format!(
                    "parameter '{}' has type {}, got {}",
                    self.name,
                    self.kind.name(),
                    value_type_name(value)
                ))
            }
        };
        self.check_range(&v)?;
        Ok(v)
    }

    fn check_range(&self, v: &ParameterValue) -> Result<(), String> {
        let out = |what: String| {
            Err(format!(
                "parameter '{}': {what} outside the range {}",
                self.name,
                match self.range {
                    Range::None => String::new(),
                    Range::Integer { from, to, step: 0 } => format!("[{from}, {to}]"),
                    Range::Integer { from, to, step } => format!("[{from}, {to}] step {step}"),
                    Range::Double { from, to } if to == f64::INFINITY => format!("[{from}, inf]"),
                    Range::Double { from, to } => format!("[{from}, {to}]"),
                }
            ))
        };
        let int_ok = |i: i64, from: i64, to: i64, step: i64| {
            i >= from && i <= to && (step == 0 || i == to || (i - from) % step == 0)
        };
        let bad = match (self.range, v) {
            (Range::Integer { from, to, step }, ParameterValue::Integer(i)) => {
                (!int_ok(*i, from, to, step)).then(|| format!("{i}"))
            }
            (Range::Integer { from, to, step }, ParameterValue::IntegerArray(v)) => v
                .iter()
                .enumerate()
                .find(|(_, i)| !int_ok(**i, from, to, step))
                .map(|(k, i)| format!("[{k}] = {i}")),
            (Range::Double { from, to }, ParameterValue::Double(d)) => {
                (!(*d >= from && *d <= to)).then(|| format!("{d}"))
            }
            (Range::Double { from, to }, ParameterValue::DoubleArray(v)) => v
                .iter()
                .enumerate()
                .find(|(_, d)| !(**d >= from && **d <= to))
                .map(|(k, d)| format!("[{k}] = {d}")),
            _ => None,
        };
        if let Some(what) = bad {
            return out(what);
        }
        Ok(())
    }
}

/// The declared parameters of a node and their values.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ParameterTable {
    entries: BTreeMap<String, (Declaration, ParameterValue)>,
}

impl ParameterTable {
    /// An empty table.
    pub fn new() -> Self {
        Self::default()
    }

    /// Declares `d` with `value` (`NotSet` for a parameter without a value).
    pub fn declare(&mut self, d: Declaration, value: ParameterValue) {
        self.entries.insert(d.name.clone(), (d, value));
    }

    /// The declaration of `name`.
    pub fn declaration(&self, name: &str) -> Option<&Declaration> {
        self.entries.get(name).map(|(d, _)| d)
    }

    /// The value of `name` (`None` if undeclared).
    pub fn get(&self, name: &str) -> Option<&ParameterValue> {
        self.entries.get(name).map(|(_, v)| v)
    }

    /// Every declared name, sorted.
    pub fn names(&self) -> Vec<String> {
        self.entries.keys().cloned().collect()
    }

    /// The checks of a set of `name` to `value` before the node sees it: declared, writable,
    /// of its type, in range. Returns the value in the parameter's type.
    ///
    /// # Errors
    /// The reason, naming the parameter.
    pub fn check(&self, name: &str, value: &ParameterValue) -> Result<ParameterValue, String> {
        let Some((d, _)) = self.entries.get(name) else {
            return Err(format!("parameter '{name}' is not declared"));
        };
        if let Some(why) = &d.read_only {
            return Err(format!("parameter '{name}' is read-only: {why}"));
        }
        if matches!(value, ParameterValue::NotSet) {
            return Err(format!(
                "parameter '{name}' cannot be unset (declared parameters stay declared)"
            ));
        }
        d.coerce(value)
    }

    /// Stores a value (after the node applied it).
    fn store(&mut self, name: &str, value: ParameterValue) {
        if let Some((_, v)) = self.entries.get_mut(name) {
            *v = value;
        }
    }

    /// `ListParameters` as rclcpp answers it: without prefixes, the names with fewer than
    /// `depth` dots (`depth` 0: all); with prefixes, each name equal to a prefix or under
    /// `prefix.` within `depth` further levels. `prefixes` of the result: the listed names'
    /// namespaces (up to their last dot), each once.
    pub fn list(&self, prefixes: &[String], depth: u64) -> rcl::ListParametersResult {
        let shallow = |rest: &str| depth == 0 || (rest.matches('.').count() as u64) < depth;
        let mut result = rcl::ListParametersResult {
            names: vec![],
            prefixes: vec![],
        };
        for name in self.entries.keys() {
            let listed = if prefixes.is_empty() {
                shallow(name)
            } else {
                prefixes.iter().any(|p| {
                    name == p
                        || name
                            .strip_prefix(p.as_str())
                            .and_then(|r| r.strip_prefix('.'))
                            .is_some_and(|r| shallow(&format!(".{r}")))
                })
            };
            if listed {
                result.names.push(name.clone());
                if let Some((ns, _)) = name.rsplit_once('.') {
                    if !result.prefixes.iter().any(|p| p == ns) {
                        result.prefixes.push(ns.to_string());
                    }
                }
            }
        }
        result
    }

    fn describe(&self, names: &[String]) -> Vec<raw::ParameterDescriptor> {
        names
            .iter()
            .map(|n| match self.entries.get(n) {
                Some((d, _)) => d.descriptor(),
                // rclcpp answers an undeclared name with an empty descriptor of that name.
                None => raw::ParameterDescriptor {
                    name: n.clone(),
                    r#type: raw::ParameterType::NOT_SET,
                    description: String::new(),
                    additional_constraints: String::new(),
                    read_only: false,
                    dynamic_typing: false,
                    floating_point_range: vec![],
                    integer_range: vec![],
                },
            })
            .collect()
    }

    fn values(&self, names: &[String]) -> Vec<raw::ParameterValue> {
        names
            .iter()
            .map(|n| {
                self.get(n)
                    .cloned()
                    .unwrap_or(ParameterValue::NotSet)
                    .into()
            })
            .collect()
    }

    fn types(&self, names: &[String]) -> Vec<u8> {
        names
            .iter()
            .map(|n| match self.entries.get(n) {
                Some((_, v)) => ParameterValue::to_parameter_type_raw(v),
                None => raw::ParameterType::NOT_SET,
            })
            .collect()
    }
}

/// What the node does with an accepted set: the parameters (checked by the table, in their
/// types) all at once. `Ok` stores the values; `Err(reason)` refuses the whole set and nothing
/// changes. It runs on the parameter thread, never on the control path.
pub type SetHandler = Box<dyn FnMut(&[(String, ParameterValue)]) -> Result<(), String> + Send>;

/// One set request answered: checks, the handler, and the values stored on success.
///
/// # Errors
/// The reason the set was refused (nothing stored).
pub fn apply_set(
    table: &Mutex<ParameterTable>,
    handler: &mut SetHandler,
    params: &[(String, ParameterValue)],
) -> Result<(), String> {
    let checked = {
        let t = table.lock().unwrap_or_else(|e| e.into_inner());
        let mut checked = Vec::with_capacity(params.len());
        for (name, value) in params {
            if checked.iter().any(|(n, _): &(String, _)| n == name) {
                return Err(format!("parameter '{name}' appears twice in one request"));
            }
            checked.push((name.clone(), t.check(name, value)?));
        }
        checked
    };
    // The table is not locked while the node applies the set (a redesign may take a while;
    // get/list/describe keep answering with the values in use).
    // A panic in the handler (a bug) refuses the set instead of ending the services.
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| handler(&checked))).unwrap_or_else(
        |_| {
            Err(
                "the node failed while applying the set (it panicked); the values were not stored"
                    .into(),
            )
        },
    )?;
    let mut t = table.lock().unwrap_or_else(|e| e.into_inner());
    for (name, value) in checked {
        t.store(&name, value);
    }
    Ok(())
}

/// ROS 2's service QoS (rmw_qos_profile_services_default): reliable, volatile, keep last 10.
pub fn service_qos() -> QosProfile {
    QosProfile::subscription_default()
        .reliability(Reliability::Reliable {
            when_full: WhenFull::DEFAULT,
        })
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 10 })
}

/// CycloneDDS's vendor id, the first two bytes of its GUID prefixes.
const CYCLONE_VENDOR: [u8; 2] = [0x01, 0x10];

fn from_cyclone(id: &RmwRequestId) -> bool {
    id.writer_gid.to_bytes16()[..2] == CYCLONE_VENDOR
}

/// One service: a server per request/reply mapping on the same topics.
struct Service<Req: Message, Resp: Message> {
    enhanced: Server<Req, Resp>,
    cyclone: Server<Req, Resp>,
}

impl<Req, Resp> Service<Req, Resp>
where
    Req: Message + Clone + 'static,
    Resp: Message + 'static,
{
    fn new(
        node: &mut ros2_client::Node,
        fq_node: &str,
        service: &str,
        type_name: &str,
    ) -> Result<Self, NodeError> {
        let name = Name::new(fq_node, service).map_err(|e| NodeError::Dds {
            what: format!("service name {fq_node}/{service}"),
            reason: e.to_string(),
        })?;
        let type_name = ServiceTypeName::new("rcl_interfaces", type_name);
        let mut server = |mapping| {
            node.create_server(mapping, &name, &type_name, service_qos(), service_qos())
                .map_err(|e| NodeError::Dds {
                    what: format!("service {fq_node}/{service} ({mapping:?} mapping)"),
                    reason: e.to_string(),
                })
        };
        Ok(Self {
            enhanced: server(ServiceMapping::Enhanced)?,
            cyclone: server(ServiceMapping::Cyclone)?,
        })
    }

    /// Answers waiting requests; whether there were any.
    fn poll(&self, mut answer: impl FnMut(Req) -> Resp) -> bool {
        let mut any = false;
        for (server, cyclone) in [(&self.enhanced, false), (&self.cyclone, true)] {
            loop {
                match server.receive_request() {
                    Ok(Some((id, req))) => {
                        // The other mapping's server answers this client.
                        if from_cyclone(&id) != cyclone {
                            continue;
                        }
                        any = true;
                        let response = answer(req);
                        if let Err(e) = server.send_response(id, response) {
                            eprintln!("parameter service: reply not sent: {e:?}");
                        }
                    }
                    Ok(None) => break,
                    // A request in the other mapping's layout that does not decode in this one.
                    Err(_) => continue,
                }
            }
        }
        any
    }
}

struct Services {
    list: Service<rcl::ListParametersRequest, rcl::ListParametersResponse>,
    describe: Service<rcl::DescribeParametersRequest, rcl::DescribeParametersResponse>,
    get: Service<rcl::GetParametersRequest, rcl::GetParametersResponse>,
    types: Service<rcl::GetParameterTypesRequest, rcl::GetParameterTypesResponse>,
    set: Service<rcl::SetParametersRequest, rcl::SetParametersResponse>,
    set_atomically: Service<rcl::SetParametersRequest, rcl::SetParametersAtomicallyResponse>,
}

fn result(r: Result<(), String>) -> raw::SetParametersResult {
    match r {
        Ok(()) => raw::SetParametersResult {
            successful: true,
            reason: String::new(),
        },
        Err(reason) => raw::SetParametersResult {
            successful: false,
            reason,
        },
    }
}

impl Services {
    fn poll(&self, table: &Mutex<ParameterTable>, handler: &mut SetHandler) -> bool {
        let lock = || table.lock().unwrap_or_else(|e| e.into_inner());
        let mut any = self.list.poll(|r| rcl::ListParametersResponse {
            result: lock().list(&r.prefixes, r.depth),
        });
        any |= self.describe.poll(|r| rcl::DescribeParametersResponse {
            values: lock().describe(&r.names),
        });
        any |= self.get.poll(|r| rcl::GetParametersResponse {
            values: lock().values(&r.names),
        });
        any |= self.types.poll(|r| rcl::GetParameterTypesResponse {
            values: lock().types(&r.names),
        });
        any |= self.set.poll(|r| rcl::SetParametersResponse {
            // One result per parameter, each set on its own (rclcpp's set_parameters).
            results: r
                .parameter
                .into_iter()
                .map(|p| result(apply_set(table, handler, &[(p.name, p.value.into())])))
                .collect(),
        });
        any |= self
            .set_atomically
            .poll(|r| rcl::SetParametersAtomicallyResponse {
                result: result(apply_set(
                    table,
                    handler,
                    &r.parameter
                        .into_iter()
                        .map(|p| (p.name, p.value.into()))
                        .collect::<Vec<_>>(),
                )),
            });
        any
    }
}

/// The six parameter services of a node, answered on their own thread until dropped.
pub struct ParameterServer {
    table: Arc<Mutex<ParameterTable>>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl ParameterServer {
    /// Creates the services of `node` over `table` and starts answering them; accepted sets go
    /// to `handler`.
    ///
    /// # Errors
    /// DDS cannot create a service's endpoints, or the thread cannot start.
    pub fn start(
        node: &mut RosNode,
        table: ParameterTable,
        mut handler: SetHandler,
    ) -> Result<Self, NodeError> {
        let fq = node.names().fully_qualified_node();
        let n = node.ros2();
        let services = Services {
            list: Service::new(n, &fq, "list_parameters", "ListParameters")?,
            describe: Service::new(n, &fq, "describe_parameters", "DescribeParameters")?,
            get: Service::new(n, &fq, "get_parameters", "GetParameters")?,
            types: Service::new(n, &fq, "get_parameter_types", "GetParameterTypes")?,
            set: Service::new(n, &fq, "set_parameters", "SetParameters")?,
            set_atomically: Service::new(
                n,
                &fq,
                "set_parameters_atomically",
                "SetParametersAtomically",
            )?,
        };
        let table = Arc::new(Mutex::new(table));
        let stop = Arc::new(AtomicBool::new(false));
        let thread = {
            let (table, stop) = (Arc::clone(&table), Arc::clone(&stop));
            std::thread::Builder::new()
                .name(format!("params {fq}"))
                .spawn(move || {
                    while !stop.load(Ordering::SeqCst) {
                        if !services.poll(&table, &mut handler) {
                            std::thread::sleep(Duration::from_millis(5));
                        }
                    }
                })
                .map_err(|e| NodeError::Dds {
                    what: format!("parameter thread of {fq}"),
                    reason: e.to_string(),
                })?
        };
        Ok(Self {
            table,
            stop,
            thread: Some(thread),
        })
    }

    /// The current value of `name`.
    pub fn get(&self, name: &str) -> Option<ParameterValue> {
        self.table
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .get(name)
            .cloned()
    }
}

impl Drop for ParameterServer {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table() -> ParameterTable {
        let mut t = ParameterTable::new();
        t.declare(
            Declaration::new("plant", Kind::String, "the plant").read_only("fixes the topics"),
            ParameterValue::String("quadrotor".into()),
        );
        t.declare(
            Declaration::new("controller.output_weights", Kind::DoubleArray, "Q_y").range(
                Range::Double {
                    from: 0.0,
                    to: f64::INFINITY,
                },
            ),
            ParameterValue::DoubleArray(vec![1.0, 2.0]),
        );
        t.declare(
            Declaration::new("controller.solver.iterations", Kind::Integer, "FGM budget").range(
                Range::Integer {
                    from: 1,
                    to: 10_000,
                    step: 0,
                },
            ),
            ParameterValue::Integer(30),
        );
        t
    }

    #[test]
    fn checks_name_the_parameter_and_the_rule() {
        let t = table();
        let e = t
            .check("plant", &ParameterValue::String("ph".into()))
            .unwrap_err();
        assert_eq!(e, "parameter 'plant' is read-only: fixes the topics");
        let e = t.check("nope", &ParameterValue::Integer(1)).unwrap_err();
        assert_eq!(e, "parameter 'nope' is not declared");
        let e = t
            .check(
                "controller.output_weights",
                &ParameterValue::String("x".into()),
            )
            .unwrap_err();
        assert_eq!(
            e,
            "parameter 'controller.output_weights' has type double array, got string"
        );
        let e = t
            .check(
                "controller.output_weights",
                &ParameterValue::DoubleArray(vec![1.0, -1.0]),
            )
            .unwrap_err();
        assert!(e.ends_with("[1] = -1 outside the range [0, inf]"), "{e}");
        let e = t
            .check("controller.solver.iterations", &ParameterValue::Integer(0))
            .unwrap_err();
        assert!(e.contains("0 outside the range [1, 10000]"), "{e}");
        assert_eq!(
            t.check(
                "controller.output_weights",
                &ParameterValue::IntegerArray(vec![3, 4])
            ),
            Ok(ParameterValue::DoubleArray(vec![3.0, 4.0]))
        );
        assert!(t
            .check("controller.solver.iterations", &ParameterValue::NotSet)
            .is_err());
    }

    #[test]
    fn a_refused_set_stores_nothing_and_an_accepted_one_all() {
        let table = Mutex::new(table());
        let seen = Arc::new(Mutex::new(Vec::new()));
        let seen_in = Arc::clone(&seen);
        let mut handler: SetHandler = Box::new(move |p| {
            seen_in.lock().unwrap().push(p.len());
            match p.iter().find(|(n, _)| n == "controller.solver.iterations") {
                Some((_, ParameterValue::Integer(i))) if *i > 100 => {
                    Err("controller.solver.iterations: too many for the sample time".into())
                }
                _ => Ok(()),
            }
        });
        let both = |w: f64, it: i64| {
            vec![
                (
                    "controller.output_weights".to_string(),
                    ParameterValue::DoubleArray(vec![w, w]),
                ),
                (
                    "controller.solver.iterations".to_string(),
                    ParameterValue::Integer(it),
                ),
            ]
        };
        // The handler refuses: neither value is stored.
        assert!(apply_set(&table, &mut handler, &both(5.0, 500)).is_err());
        let t = table.lock().unwrap().clone();
        assert_eq!(
            t.get("controller.output_weights"),
            Some(&ParameterValue::DoubleArray(vec![1.0, 2.0]))
        );
        // A table check refuses: the handler is not called.
        assert!(apply_set(
            &table,
            &mut handler,
            &[("plant".into(), ParameterValue::String("ph".into()))]
        )
        .is_err());
        assert_eq!(*seen.lock().unwrap(), vec![2]);
        apply_set(&table, &mut handler, &both(5.0, 50)).unwrap();
        let t = table.lock().unwrap().clone();
        assert_eq!(
            t.get("controller.output_weights"),
            Some(&ParameterValue::DoubleArray(vec![5.0, 5.0]))
        );
        assert_eq!(
            t.get("controller.solver.iterations"),
            Some(&ParameterValue::Integer(50))
        );
    }

    #[test]
    fn a_panicking_handler_refuses_the_set_and_the_services_go_on() {
        let table = Mutex::new(table());
        let mut handler: SetHandler = Box::new(|_| panic!("a bug"));
        let set = [(
            "controller.solver.iterations".to_string(),
            ParameterValue::Integer(5),
        )];
        let e = apply_set(&table, &mut handler, &set).unwrap_err();
        assert!(e.contains("panicked"), "{e}");
        assert_eq!(
            table.lock().unwrap().get("controller.solver.iterations"),
            Some(&ParameterValue::Integer(30))
        );
    }

    #[test]
    fn list_follows_rclcpp() {
        let t = table();
        let all = t.list(&[], 0);
        assert_eq!(
            all.names,
            [
                "controller.output_weights",
                "controller.solver.iterations",
                "plant"
            ]
        );
        assert_eq!(all.prefixes, ["controller", "controller.solver"]);
        assert_eq!(t.list(&[], 1).names, ["plant"]);
        // The separator after the prefix counts towards the depth, as in rclcpp.
        assert!(t.list(&["controller".into()], 1).names.is_empty());
        assert_eq!(
            t.list(&["controller".into()], 2).names,
            ["controller.output_weights"]
        );
        assert_eq!(t.list(&["controller".into()], 0).names.len(), 2);
    }

    #[test]
    fn descriptors_carry_type_read_only_and_range() {
        let t = table();
        let d = t.describe(&[
            "plant".into(),
            "controller.solver.iterations".into(),
            "x".into(),
        ]);
        assert_eq!(d[0].r#type, raw::ParameterType::STRING);
        assert!(d[0].read_only);
        assert!(d[0]
            .additional_constraints
            .contains("read-only: fixes the topics"));
        assert_eq!(d[1].integer_range.len(), 1);
        assert_eq!(
            (
                d[1].integer_range[0].from_value,
                d[1].integer_range[0].to_value
            ),
            (1, 10_000)
        );
        assert_eq!(d[2].r#type, raw::ParameterType::NOT_SET);
        assert_eq!(
            t.types(&["plant".into(), "x".into()]),
            vec![raw::ParameterType::STRING, raw::ParameterType::NOT_SET]
        );
    }
}
