//! mpc_node over DDS against bad input: NaN fields, a non-unit quaternion, a reference
//! outside the envelope, a stale state, and time jumping back. The node runs as its own RustDDS
//! participant (a thread, through its library entry point) with `use_sim_time`; this test
//! drives `/clock`, the state and the reference by hand. It must never panic, every command must
//! be finite and inside the input bounds, and each fault must be named in SolverStats. Runs in a
//! loopback-only network namespace.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use fgmpc_tests::netns;
use mpc_core::plant::QuadrotorParams;
use mpc_node::node::{self, NodeOptions};
use mpc_ros::convert::{self, PlantKind};
use mpc_ros::msg::{Clock, Odometry, PoseStamped, SolverStats, Time, WrenchStamped};
use mpc_ros::node::{NodeConfig, RosNode, Subscription};
use mpc_ros::qos;
use mpc_ros::ros2_client::qos::History;

const TS_NS: i64 = 50_000_000;
/// Upper bound for anything the test waits for: generous for a loaded 2-core machine, and only
/// reached when the event does not come at all.
const PATIENCE: Duration = Duration::from_secs(30);
/// Best-effort messages (state, /clock) are sent again after this long without an answer.
const RESEND: Duration = Duration::from_millis(250);

fn wait_for<T>(timeout: Duration, mut f: impl FnMut() -> Option<T>) -> Option<T> {
    let start = Instant::now();
    while start.elapsed() < timeout {
        if let Some(v) = f() {
            return Some(v);
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    None
}

#[test]
fn mpc_node_over_dds_holds_safe_commands_and_says_why() {
    netns::run_in_loopback_ns("mpc_node_over_dds_holds_safe_commands_and_says_why", || {
        let mut options = NodeOptions::defaults(PlantKind::Quadrotor);
        options.use_sim_time = true;
        let stop = AtomicBool::new(false);
        let p = QuadrotorParams::default();
        let (lo, hi) = (p.input_lower(), p.input_upper());
        std::thread::scope(|scope| {
            let controller = scope.spawn(|| {
                let mut n =
                    RosNode::new(NodeConfig::new("mpc_node", "/quadrotor").unwrap()).unwrap();
                node::run(&mut n, &options, &stop)
            });
            let mut t = RosNode::new(NodeConfig::new("tester", "/quadrotor").unwrap()).unwrap();
            let deep = |q: mpc_ros::ros2_client::qos::QosProfile| {
                q.history(History::KeepLast { depth: 10_000 })
            };
            let state = t.publisher::<Odometry>("state", qos::state()).unwrap();
            let reference = t
                .publisher::<PoseStamped>("reference", qos::reference())
                .unwrap();
            let clock = t.clock_publisher().unwrap();
            let cmd: Subscription<WrenchStamped> =
                t.subscription("cmd", deep(qos::command())).unwrap();
            let stats: Subscription<SolverStats> =
                t.subscription("mpc/stats", deep(qos::stats())).unwrap();
            let matched = wait_for(PATIENCE, || {
                let n = &t;
                (state.subscription_count(n) == 1
                    && stats.publisher_count(n) == 1
                    && cmd.publisher_count(n) == 1)
                    .then_some(())
            });
            assert!(matched.is_some(), "mpc_node not discovered");

            let mut commands = vec![];
            // Stats (stamp, status) in order of receipt: one reliable writer, so in the order
            // the node published them.
            let mut seen: Vec<(i64, u8)> = vec![];
            let drain = |commands: &mut Vec<[f64; 4]>, seen: &mut Vec<(i64, u8)>| {
                while let Some((m, _)) = cmd.take().unwrap() {
                    commands.push(convert::input_from_wrench(&m));
                }
                while let Some((m, _)) = stats.take().unwrap() {
                    seen.push((m.header.stamp.to_nanos(), m.status));
                }
            };
            let tick = |k: i64| {
                clock
                    .publish(Clock {
                        clock: Time::from_nanos(k * TS_NS),
                    })
                    .unwrap();
            };
            let x0 = mpc_core::design::quadrotor::paper_scenario(&p).x0;
            // /clock and the state of step k, then the status reported for that stamp. Both
            // topics are best effort: until the report comes, they are sent again every
            // 250 ms (the node answers a repeated state with the same decision).
            let step = |k: i64,
                        m: Odometry,
                        commands: &mut Vec<[f64; 4]>,
                        seen: &mut Vec<(i64, u8)>|
             -> u8 {
                let mut sent: Option<Instant> = None;
                wait_for(PATIENCE, || {
                    if sent.is_none_or(|t| t.elapsed() > RESEND) {
                        tick(k);
                        state.publish(m.clone()).unwrap();
                        sent = Some(Instant::now());
                    }
                    drain(commands, seen);
                    seen.iter()
                        .find(|(s, _)| *s == k * TS_NS)
                        .map(|(_, st)| *st)
                })
                .unwrap_or_else(|| panic!("no stats for step {k}: {seen:?}"))
            };
            // Node time at clock tick k (sent again every 250 ms) until a report says `status`.
            let until_reported = |k: i64,
                                  status: u8,
                                  commands: &mut Vec<[f64; 4]>,
                                  seen: &mut Vec<(i64, u8)>|
             -> usize {
                let mut sent: Option<Instant> = None;
                wait_for(PATIENCE, || {
                    if sent.is_none_or(|t| t.elapsed() > RESEND) {
                        tick(k);
                        sent = Some(Instant::now());
                    }
                    drain(commands, seen);
                    seen.iter().position(|(_, s)| *s == status)
                })
                .unwrap_or_else(|| panic!("no report with status {status}: {seen:?}"))
            };
            let good = |k: i64| convert::odometry_from_state(&x0, Time::from_nanos(k * TS_NS));

            assert!(
                step(0, good(0), &mut commands, &mut seen) <= SolverStats::STATUS_MAX_ITERATIONS
            );
            let mut nan = good(1);
            nan.twist.twist.linear.x = f64::NAN;
            assert_eq!(
                step(1, nan, &mut commands, &mut seen),
                SolverStats::STATUS_NON_FINITE_INPUT
            );
            let mut skew = good(2);
            skew.pose.pose.orientation.w = 1.5;
            assert_eq!(
                step(2, skew, &mut commands, &mut seen),
                SolverStats::STATUS_INVALID_STATE
            );
            let mut inf = good(3);
            inf.pose.pose.position.z = f64::INFINITY;
            assert_eq!(
                step(3, inf, &mut commands, &mut seen),
                SolverStats::STATUS_NON_FINITE_INPUT
            );
            // A reference outside the envelope: good states are still controlled (towards the
            // last good reference) until it arrives, then every report names it.
            reference
                .publish(convert::pose_reference(
                    [0.0, 0.0, -5.0],
                    0.0,
                    Time::default(),
                ))
                .unwrap();
            let mut k = 4;
            loop {
                let status = step(k, good(k), &mut commands, &mut seen);
                if status == SolverStats::STATUS_INVALID_REFERENCE {
                    break;
                }
                assert!(
                    status <= SolverStats::STATUS_MAX_ITERATIONS,
                    "step {k}: {status}"
                );
                k += 1;
            }
            // Stale: /clock runs on past `stale_periods` (3) samples, no state.
            for j in k + 1..k + 8 {
                tick(j);
            }
            until_reported(
                k + 7,
                SolverStats::STATUS_STALE_STATE,
                &mut commands,
                &mut seen,
            );
            // A simulator restart: time jumps back to 0.
            let jump = until_reported(0, SolverStats::STATUS_TIME_JUMP, &mut commands, &mut seen);
            // Everything reported before the jump is older (in order, one reliable writer):
            // forget it, so that the restarted run's stamps are not confused with the first's.
            seen.drain(..=jump);
            // A good reference again: the restarted run is controlled once it arrives.
            reference
                .publish(convert::pose_reference(
                    [0.0, 0.0, 1.0],
                    0.0,
                    Time::default(),
                ))
                .unwrap();
            let mut k = 0;
            loop {
                let status = step(k, good(k), &mut commands, &mut seen);
                if status <= SolverStats::STATUS_MAX_ITERATIONS {
                    break;
                }
                assert_eq!(
                    status,
                    SolverStats::STATUS_INVALID_REFERENCE,
                    "restarted step {k}"
                );
                k += 1;
            }

            stop.store(true, Ordering::SeqCst);
            let summary = controller.join().expect("mpc_node must not panic").unwrap();
            eprintln!(
                "statuses {:?}, {} commands",
                summary.commands_by_status,
                commands.len()
            );
            assert!(!commands.is_empty());
            for u in &commands {
                for i in 0..4 {
                    assert!(u[i].is_finite() && u[i] >= lo[i] && u[i] <= hi[i], "{u:?}");
                }
            }
        });
    });
}
