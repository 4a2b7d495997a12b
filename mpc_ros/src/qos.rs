//! The QoS profiles of method §5's table, set explicitly (ros2-client's defaults are not ROS's),
//! and their rosbag2 `offered_qos_profiles` YAML form.
//!
//! The rule (issue 11): every writer offers at least what a stock rclcpp subscription requests by
//! default, and every reader requests at most what a stock rclcpp publisher offers by default.
//! rclcpp's default (`rclcpp::QoS(10)`, rmw's default profile) is reliable, volatile, keep last
//! 10, for publishers and subscriptions alike. A writer matches a reader when it is at least as
//! reliable (reliable > best effort) and at least as durable (transient local > volatile) as the
//! reader asks. So every writer but `/clock`'s is reliable (volatile, or transient local for the
//! scenario's latched references, which late joiners that ask for it still get), and every reader
//! is volatile ([`reader_for`]): reliable, or best effort for the plant state
//! ([`state_reader`]). `/clock` keeps rclcpp's clock QoS (`rclcpp::ClockQoS`: best effort, keep
//! last 1) on both sides, which rclcpp's time source subscribes with. History depth is not part
//! of matching.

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

/// The plant-state writer (`/quadrotor/state`, `/ph/state`, `/linear/state`): reliable,
/// volatile, keep last 10 (rclcpp's default), so a default rclcpp subscription matches it and
/// gets every state.
pub const fn state() -> QosProfile {
    QosProfile::subscription_default()
        .reliability(reliable())
        .history(keep_last(10))
}

/// The plant-state readers (mpc_node, the recorder): best effort, volatile, keep last 10. Best
/// effort requests the least, so it matches every state writer: ours, a default rclcpp
/// publisher and a sensor-data (`rclcpp::SensorDataQoS`, best-effort) one. It also keeps the
/// loop's state stream as it was (each state as it arrives): RustDDS reliable readers of the
/// lockstep state stream stalled in our tests (a reader that fell behind never received the
/// rest), which a controller must not.
pub const fn state_reader() -> QosProfile {
    state().reliability(Reliability::BestEffort)
}

/// Commands (`/quadrotor/cmd`, `/ph/cmd`): reliable, keep last 10.
pub const fn command() -> QosProfile {
    QosProfile::subscription_default()
        .reliability(reliable())
        .history(keep_last(10))
}

/// The scenario's reference writer (`/quadrotor/reference`, `/ph/reference`,
/// `/linear/reference`): reliable, transient local, keep last 1, so a late-joining reader that
/// asks for transient local still gets the last reference ("latched"), and a default
/// (volatile) reader matches too.
pub const fn reference() -> QosProfile {
    QosProfile::subscription_default()
        .reliability(reliable())
        .durability(Durability::TransientLocal)
        .history(keep_last(1))
}

/// The reference readers (mpc_node, the recorder): reliable, volatile, keep last 1, which
/// matches the scenario's transient-local writer and a default (volatile) rclcpp publisher
/// alike. (A transient-local reader would not match the latter.)
pub const fn reference_reader() -> QosProfile {
    reader_for(reference())
}

/// The reader profile for a topic whose writers offer `offered`: the same, but volatile, so
/// that it also matches rclcpp's default (volatile) publishers.
pub const fn reader_for(offered: QosProfile) -> QosProfile {
    offered.durability(Durability::Volatile)
}

/// What a writer that republishes `recorded` (`fgmpc play`) offers: at least reliable, so that a
/// default rclcpp subscription matches it, except on `/clock` (rclcpp's clock QoS is best
/// effort, and so are the readers of `/clock`).
pub fn offered_to_stock_readers(topic: &str, recorded: QosProfile) -> QosProfile {
    if topic == "/clock" || matches!(recorded.reliability, Reliability::Reliable { .. }) {
        recorded
    } else {
        recorded.reliability(reliable())
    }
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
        assert_eq!(state_reader().reliability, Reliability::BestEffort);
        assert_eq!(state_reader().durability, Durability::Volatile);
        for p in [state(), command(), stats()] {
            assert!(matches!(p.reliability, Reliability::Reliable { .. }));
            assert_eq!(p.durability, Durability::Volatile);
            assert_eq!(p.history, keep_last(10));
        }
        assert!(matches!(
            reference().reliability,
            Reliability::Reliable { .. }
        ));
        assert_eq!(reference().durability, Durability::TransientLocal);
        assert_eq!(reference_reader().durability, Durability::Volatile);
        assert!(matches!(
            reference_reader().reliability,
            Reliability::Reliable { .. }
        ));
    }

    #[test]
    fn played_topics_are_offered_reliable_but_the_clock() {
        let best_effort = command().reliability(Reliability::BestEffort);
        let state = offered_to_stock_readers("/quadrotor/state", best_effort.clone());
        assert!(matches!(state.reliability, Reliability::Reliable { .. }));
        assert_eq!(state.history, keep_last(10));
        assert_eq!(offered_to_stock_readers("/clock", clock()), clock());
        assert_eq!(offered_to_stock_readers("/x", reference()), reference());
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
        assert_eq!(v[1]["reliability"].as_str(), Some("reliable"));
        assert_eq!(v[1]["depth"].as_u64(), Some(10));
        let old: serde_yaml::Value =
            serde_yaml::from_str(&offered_qos_profiles(&[command()], 8)).unwrap();
        assert_eq!(old[0]["history"].as_u64(), Some(1));
        assert_eq!(old[0]["reliability"].as_u64(), Some(1));
        assert_eq!(old[0]["durability"].as_u64(), Some(2));
        assert_eq!(old[0]["liveliness"].as_u64(), Some(1));
    }
}
