//! The QoS profiles of method §5's table, set explicitly (ros2-client's defaults are not ROS's),
//! and their rosbag2 `offered_qos_profiles` YAML form.
//!
//! A reader and a writer of one topic must use the same profile: a best-effort writer does not
//! match a reliable reader, and a volatile writer does not match a transient-local reader.

use ros2_client::qos::{Durability, History, Liveliness, QosProfile, Reliability, WhenFull};

const fn keep_last(depth: usize) -> History {
    History::KeepLast { depth }
}

const fn reliable() -> Reliability {
    Reliability::Reliable {
        when_full: WhenFull::DEFAULT,
    }
}

/// `/clock`: best effort, keep last 1 (rclcpp's clock QoS).
pub const fn clock() -> QosProfile {
    QosProfile::subscription_default()
        .reliability(Reliability::BestEffort)
        .history(keep_last(1))
}

/// Plant state (`/quadrotor/state`, `/ph/state`): best effort, keep last 5 (sensor data).
pub const fn state() -> QosProfile {
    QosProfile::subscription_default()
        .reliability(Reliability::BestEffort)
        .history(keep_last(5))
}

/// Commands (`/quadrotor/cmd`, `/ph/cmd`): reliable, keep last 10.
pub const fn command() -> QosProfile {
    QosProfile::subscription_default()
        .reliability(reliable())
        .history(keep_last(10))
}

/// References (`/quadrotor/reference`, `/ph/reference`): reliable, transient local, keep last 1,
/// so a late-joining controller still gets the last reference ("latched").
pub const fn reference() -> QosProfile {
    QosProfile::subscription_default()
        .reliability(reliable())
        .durability(Durability::TransientLocal)
        .history(keep_last(1))
}

/// Solver reports (`/<plant>/mpc/stats`): reliable, keep last 10.
pub const fn stats() -> QosProfile {
    command()
}

/// The rosbag2 `offered_qos_profiles` value for topics offered by `profiles` (one entry each),
/// in the form of bag metadata `version` (rosbag2 writes enum names from version 9 and integers
/// before; both read back everywhere from the matching version on). Unset durations are written
/// as rmw's "unspecified" `{sec: 0, nsec: 0}`.
pub fn offered_qos_profiles(profiles: &[QosProfile], version: u32) -> String {
    let mut out = String::new();
    for p in profiles {
        let named = version >= 9;
        let (history, depth) = match p.history {
            History::KeepLast { depth } => (if named { "keep_last" } else { "1" }, depth),
            History::KeepAll => (if named { "keep_all" } else { "2" }, 0),
        };
        let reliability = match (p.reliability, named) {
            (Reliability::Reliable { .. }, true) => "reliable",
            (Reliability::Reliable { .. }, false) => "1",
            (Reliability::BestEffort, true) => "best_effort",
            (Reliability::BestEffort, false) => "2",
        };
        let durability = match (p.durability, named) {
            (Durability::TransientLocal, true) => "transient_local",
            (Durability::TransientLocal, false) => "1",
            (Durability::Volatile, true) => "volatile",
            (Durability::Volatile, false) => "2",
        };
        let liveliness = match (p.liveliness, named) {
            (Liveliness::Automatic, true) => "automatic",
            (Liveliness::Automatic, false) => "1",
            (Liveliness::ManualByTopic, true) => "manual_by_topic",
            (Liveliness::ManualByTopic, false) => "3",
        };
        let duration = |d: Option<std::time::Duration>| {
            let (sec, nsec) = d.map_or((0, 0), |d| (d.as_secs(), d.subsec_nanos()));
            format!("\n    sec: {sec}\n    nsec: {nsec}")
        };
        out.push_str(&format!(
            "- history: {history}\n  depth: {depth}\n  reliability: {reliability}\n  \
             durability: {durability}\n  deadline:{}\n  lifespan:{}\n  liveliness: {liveliness}\n  \
             liveliness_lease_duration:{}\n  avoid_ros_namespace_conventions: false\n",
            duration(p.deadline),
            duration(p.lifespan),
            duration(p.liveliness_lease),
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn profiles_follow_spec_table() {
        assert_eq!(clock().reliability, Reliability::BestEffort);
        assert_eq!(clock().history, keep_last(1));
        assert_eq!(state().reliability, Reliability::BestEffort);
        assert_eq!(state().history, keep_last(5));
        for p in [command(), stats()] {
            assert!(matches!(p.reliability, Reliability::Reliable { .. }));
            assert_eq!(p.durability, Durability::Volatile);
            assert_eq!(p.history, keep_last(10));
        }
        assert!(matches!(
            reference().reliability,
            Reliability::Reliable { .. }
        ));
        assert_eq!(reference().durability, Durability::TransientLocal);
    }

    #[test]
    fn offered_qos_yaml_round_trips_through_a_yaml_parser() {
        let text = offered_qos_profiles(&[reference(), state()], 9);
        let v: serde_yaml::Value = serde_yaml::from_str(&text).unwrap();
        assert_eq!(v[0]["history"].as_str(), Some("keep_last"));
        assert_eq!(v[0]["depth"].as_u64(), Some(1));
        assert_eq!(v[0]["reliability"].as_str(), Some("reliable"));
        assert_eq!(v[0]["durability"].as_str(), Some("transient_local"));
        assert_eq!(v[0]["deadline"]["sec"].as_u64(), Some(0));
        assert_eq!(
            v[0]["avoid_ros_namespace_conventions"].as_bool(),
            Some(false)
        );
        assert_eq!(v[1]["reliability"].as_str(), Some("best_effort"));
        assert_eq!(v[1]["depth"].as_u64(), Some(5));
        let old: serde_yaml::Value =
            serde_yaml::from_str(&offered_qos_profiles(&[command()], 8)).unwrap();
        assert_eq!(old[0]["history"].as_u64(), Some(1));
        assert_eq!(old[0]["reliability"].as_u64(), Some(1));
        assert_eq!(old[0]["durability"].as_u64(), Some(2));
        assert_eq!(old[0]["liveliness"].as_u64(), Some(1));
    }
}
