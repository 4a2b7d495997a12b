//! Helpers for the strings a [`crate::TopicSpec`] needs: rosbag2 `offered_qos_profiles` YAML
//! and `ros2msg` schema texts with dependencies.

/// Reliability of a QoS profile.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reliability {
    /// Reliable (rmw value 1).
    Reliable,
    /// Best effort (rmw value 2).
    BestEffort,
}

/// Durability of a QoS profile.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Durability {
    /// Transient local (rmw value 1): late joiners get the last samples.
    TransientLocal,
    /// Volatile (rmw value 2).
    Volatile,
}

/// History of a QoS profile.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum History {
    /// Keep the last `depth` samples (rmw value 1).
    KeepLast(u32),
    /// Keep all samples (rmw value 2).
    KeepAll,
}

/// One offered QoS profile as rosbag2 records it. Deadline, lifespan and liveliness lease are
/// infinite and liveliness automatic, as for the publishers of method §5.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Reliability.
    pub reliability: Reliability,
    /// Durability.
    pub durability: Durability,
    /// History and depth.
    pub history: History,
}

/// rmw's infinite duration as rosbag2 (Iron and later) writes it: 2^63 − 1 ns.
const INFINITE_SEC: u64 = 9_223_372_036;
const INFINITE_NSEC: u64 = 854_775_807;

impl Qos {
    /// Reliable, volatile, keep last `depth`.
    pub fn reliable(depth: u32) -> Self {
        Self {
            reliability: Reliability::Reliable,
            durability: Durability::Volatile,
            history: History::KeepLast(depth),
        }
    }

    /// Best effort, volatile, keep last `depth`.
    pub fn best_effort(depth: u32) -> Self {
        Self {
            reliability: Reliability::BestEffort,
            durability: Durability::Volatile,
            history: History::KeepLast(depth),
        }
    }

    /// The same profile with transient-local durability.
    pub fn transient_local(self) -> Self {
        Self {
            durability: Durability::TransientLocal,
            ..self
        }
    }

    /// The `offered_qos_profiles` YAML of a single offering publisher.
    pub fn to_yaml(&self) -> String {
        offered_qos_profiles(std::slice::from_ref(self))
    }
}

/// The rosbag2 `offered_qos_profiles` YAML (a list, one entry per publisher, integer enums as
/// rosbag2 metadata version 8 writes them). Empty input gives `""`, as rosbag2 does.
pub fn offered_qos_profiles(profiles: &[Qos]) -> String {
    let mut y = String::new();
    for q in profiles {
        let (history, depth) = match q.history {
            History::KeepLast(d) => (1, d),
            History::KeepAll => (2, 0),
        };
        let reliability = match q.reliability {
            Reliability::Reliable => 1,
            Reliability::BestEffort => 2,
        };
        let durability = match q.durability {
            Durability::TransientLocal => 1,
            Durability::Volatile => 2,
        };
        let inf = format!("\n    sec: {INFINITE_SEC}\n    nsec: {INFINITE_NSEC}");
        y.push_str(&format!(
            "- history: {history}\n  depth: {depth}\n  reliability: {reliability}\n  \
             durability: {durability}\n  deadline:{inf}\n  lifespan:{inf}\n  liveliness: 1\n  \
             liveliness_lease_duration:{inf}\n  avoid_ros_namespace_conventions: false\n"
        ));
    }
    y.trim_end().to_owned()
}

/// A `ros2msg` schema text as method §6 and rosbag2 write it: the type's `.msg` text, then each
/// dependency (depth first, each once, in the order given) as `\n`, 80 `=`, `\nMSG: pkg/Type\n`
/// and its text. Dependency names may be given as `pkg/msg/Type` or `pkg/Type`; trailing newlines
/// of every text are trimmed so the separators sit on their own lines.
pub fn ros2msg_schema(text: &str, dependencies: &[(&str, &str)]) -> String {
    let mut out = text.trim_end_matches('\n').to_owned();
    for (name, dep) in dependencies {
        let short = name.replacen("/msg/", "/", 1);
        out.push('\n');
        out.push_str(&"=".repeat(80));
        out.push_str("\nMSG: ");
        out.push_str(&short);
        out.push('\n');
        out.push_str(dep.trim_end_matches('\n'));
    }
    out
}
