use super::*;
use crate::msgdef;

#[test]
fn every_mirror_matches_its_msg_file() {
    for info in all_types() {
        let spec = msgdef::parse(info.definition, info.package)
            .unwrap_or_else(|e| panic!("{}: {e}", info.ros_name()));
        let from_msg: Vec<(String, String)> = spec
            .fields
            .iter()
            .map(|f| (f.name.clone(), f.ty.to_string()))
            .collect();
        let from_rust: Vec<(String, String)> = (info.fields)()
            .into_iter()
            .map(|(n, t)| (n.to_string(), t))
            .collect();
        assert_eq!(from_rust, from_msg, "{}", info.ros_name());
        let deps: Vec<String> = (info.dependencies)()
            .iter()
            .map(|d| d.short_name())
            .collect();
        let mut sorted = deps.clone();
        sorted.sort();
        assert_eq!(
            sorted,
            spec.dependencies().into_iter().collect::<Vec<_>>(),
            "{}",
            info.ros_name()
        );
    }
}

#[test]
fn solver_status_constants_match_the_msg_file() {
    let spec = msgdef::parse(SolverStats::info().definition, "mpc_msgs").unwrap();
    let from_msg: Vec<(String, u8)> = spec
        .constants
        .iter()
        .map(|c| {
            assert_eq!(c.ty, "uint8");
            (c.name.clone(), c.value.parse().unwrap())
        })
        .collect();
    let from_rust: Vec<(String, u8)> = SolverStats::STATUS_CONSTANTS
        .iter()
        .map(|(n, v)| (n.to_string(), *v))
        .collect();
    assert_eq!(from_rust, from_msg);
    // One numbering: the .msg constants are the core's Status values (which the board link
    // carries too), name for name, and every value decodes back to its status.
    let from_core: Vec<(String, u8)> = mpc_core::status::Status::ALL
        .iter()
        .map(|s| (format!("STATUS_{}", s.name()), s.code()))
        .collect();
    assert_eq!(from_core, from_msg);
    for (name, value) in &from_msg {
        let s = mpc_core::status::Status::try_from(*value).unwrap();
        assert_eq!(format!("STATUS_{}", s.name()), *name);
        let stats = SolverStats {
            status: *value,
            ..SolverStats::default()
        };
        assert_eq!(stats.status_enum(), Some(s));
    }
}

#[test]
fn names_follow_rmw() {
    let info = Odometry::info();
    assert_eq!(info.ros_name(), "nav_msgs/msg/Odometry");
    assert_eq!(info.short_name(), "nav_msgs/Odometry");
    assert_eq!(info.dds_name(), "nav_msgs::msg::dds_::Odometry_");
    assert_eq!(
        info.message_type_name().dds_msg_type(),
        "nav_msgs::msg::dds_::Odometry_"
    );
    assert_eq!(
        SolverStats::info().dds_name(),
        "mpc_msgs::msg::dds_::SolverStats_"
    );
}

#[test]
fn schema_appends_dependencies_depth_first_once() {
    let schema = Odometry::info().schema();
    let sep = format!("\n{}\nMSG: ", "=".repeat(80));
    let parts: Vec<&str> = schema.split(&sep).collect();
    assert_eq!(parts[0], Odometry::info().definition);
    let names: Vec<&str> = parts[1..]
        .iter()
        .map(|p| p.split_once('\n').unwrap().0)
        .collect();
    assert_eq!(
        names,
        [
            "geometry_msgs/PoseWithCovariance",
            "geometry_msgs/Pose",
            "geometry_msgs/Point",
            "geometry_msgs/Quaternion",
            "geometry_msgs/TwistWithCovariance",
            "geometry_msgs/Twist",
            "geometry_msgs/Vector3",
            "std_msgs/Header",
            "builtin_interfaces/Time",
        ]
    );
    assert!(parts[1..].iter().all(|p| {
        let (name, text) = p.split_once('\n').unwrap();
        all_types()
            .iter()
            .any(|t| t.short_name() == name && t.definition == text)
    }));
    // A type without dependencies is just its text.
    assert_eq!(Time::info().schema(), Time::info().definition);
}

fn stamp() -> Header {
    Header {
        stamp: Time { sec: 1, nanosec: 2 },
        frame_id: "world".into(),
    }
}

fn round_trip<T: RosMessage>(msg: T) {
    let bytes = to_cdr(&msg);
    assert_eq!(bytes[..4], ENCAPSULATION_CDR_LE);
    let back: T = from_cdr(&bytes).unwrap();
    assert_eq!(back, msg, "{}", T::info().ros_name());
}

#[test]
fn cdr_round_trips_every_type() {
    let mut cov = Covariance::default();
    cov.0
        .iter_mut()
        .enumerate()
        .for_each(|(i, c)| *c = i as f64);
    let pose = Pose {
        position: Point {
            x: 1.0,
            y: -2.0,
            z: 3.5,
        },
        orientation: Quaternion {
            x: 0.1,
            y: 0.2,
            z: 0.3,
            w: 0.9,
        },
    };
    let twist = Twist {
        linear: Vector3 {
            x: 4.0,
            y: 5.0,
            z: 6.0,
        },
        angular: Vector3 {
            x: -1.0,
            y: -2.0,
            z: -3.0,
        },
    };
    round_trip(Time {
        sec: -5,
        nanosec: 999_999_999,
    });
    round_trip(stamp());
    round_trip(Float64 { data: 7.25 });
    round_trip(pose);
    round_trip(PoseStamped {
        header: stamp(),
        pose,
    });
    round_trip(PoseWithCovariance {
        pose,
        covariance: cov,
    });
    round_trip(twist);
    round_trip(TwistWithCovariance {
        twist,
        covariance: cov,
    });
    round_trip(WrenchStamped {
        header: stamp(),
        wrench: Wrench {
            force: twist.linear,
            torque: twist.angular,
        },
    });
    round_trip(Odometry {
        header: stamp(),
        child_frame_id: "base_link".into(),
        pose: PoseWithCovariance {
            pose,
            covariance: cov,
        },
        twist: TwistWithCovariance {
            twist,
            covariance: cov,
        },
    });
    round_trip(Clock {
        clock: Time { sec: 3, nanosec: 4 },
    });
    round_trip(PhState {
        header: stamp(),
        acid: 1e-3,
        base: 2e-3,
        buffer: 2.5e-3,
        ph: 7.0,
    });
    round_trip(FlowCommand {
        header: stamp(),
        base_flow: 0.25,
    });
    round_trip(SolverStats {
        header: stamp(),
        status: SolverStats::STATUS_MAX_ITERATIONS,
        iterations: 60,
        solve_time_us: 12.5,
        cost: 8.49,
        suboptimality_bound: 1e-3,
        model_weights: vec![0.25, 0.75],
    });
    round_trip(SolverStats::default());
    round_trip(LinearState {
        header: stamp(),
        x: vec![0.5, -1.0, 2.0e-3, 4.0],
        y: vec![-1.0, 4.0],
    });
    round_trip(LinearState::default());
    round_trip(InputVector {
        header: stamp(),
        u: vec![-25.0, 25.0],
    });
    round_trip(ReferenceVector {
        header: stamp(),
        values: vec![0.0, 10.0],
    });
    round_trip(ConstraintStats {
        header: stamp(),
        qp_status: ConstraintStats::QP_ITERATION_LIMIT,
        iterations: 24,
        cost: 149.6,
        soft_violation: 1e-3,
        hard_violation: 0.0,
        active: 7,
        saturated: 2,
        relaxed_moves: 1,
    });
}

#[test]
fn constraint_status_constants_match_the_msg_file() {
    let spec = msgdef::parse(ConstraintStats::info().definition, "mpc_msgs").unwrap();
    let from_msg: Vec<(String, u8)> = spec
        .constants
        .iter()
        .map(|c| {
            assert_eq!(c.ty, "uint8");
            (c.name.clone(), c.value.parse().unwrap())
        })
        .collect();
    let from_rust: Vec<(String, u8)> = ConstraintStats::QP_CONSTANTS
        .iter()
        .map(|(n, v)| (n.to_string(), *v))
        .collect();
    assert_eq!(from_rust, from_msg);
    let held = ConstraintStats::not_solved(Time { sec: 2, nanosec: 0 });
    assert_eq!(held.qp_status, ConstraintStats::QP_NOT_SOLVED);
    assert!(held.cost.is_nan() && held.iterations == 0);
}

#[test]
fn header_bytes_are_standard_cdr() {
    let bytes = to_cdr(&stamp());
    #[rustfmt::skip]
    let expected = [
        0x00, 0x01, 0x00, 0x00, // encapsulation: CDR little endian
        1, 0, 0, 0,             // stamp.sec
        2, 0, 0, 0,             // stamp.nanosec
        6, 0, 0, 0,             // frame_id length including the NUL
        b'w', b'o', b'r', b'l', b'd', 0,
    ];
    assert_eq!(bytes, expected);
}

#[test]
fn odometry_aligns_doubles_to_eight_bytes_of_the_body() {
    let mut odom = Odometry {
        header: stamp(),
        child_frame_id: "base_link".into(),
        ..Default::default()
    };
    odom.pose.pose.position.x = 1.5;
    let bytes = to_cdr(&odom);
    let body = &bytes[4..];
    // header: 0..18, pad to 20, child_frame_id length at 20, "base_link\0" at 24..34,
    // pad to 40 (8-aligned within the body), then pose.position.x.
    assert_eq!(body[20..24], 10u32.to_le_bytes());
    assert_eq!(&body[24..34], b"base_link\0");
    assert_eq!(body[40..48], 1.5f64.to_le_bytes());
    // 2 poses/twists of 7 + 6 doubles and 2 covariances of 36 doubles.
    assert_eq!(body.len(), 40 + 8 * (7 + 36 + 6 + 36));
}

#[test]
fn sequences_carry_a_length() {
    let stats = SolverStats {
        model_weights: vec![1.0],
        ..Default::default()
    };
    let body = &to_cdr(&stats)[4..];
    // header (12 with empty frame_id "\0": 4+4+4+1 = 13), status at 13, pad, iterations at 16,
    // doubles at 24, 32, 40, sequence length at 48, element at 56.
    assert_eq!(body[13], 0);
    assert_eq!(body[48..52], 1u32.to_le_bytes());
    assert_eq!(body[56..64], 1.0f64.to_le_bytes());
}

#[test]
fn decoding_errors_are_reported() {
    assert!(matches!(
        from_cdr::<Clock>(&[0, 1]),
        Err(CdrError::TooShort(2))
    ));
    assert!(matches!(
        from_cdr::<Clock>(&[0, 7, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0]),
        Err(CdrError::Encapsulation([0, 7]))
    ));
    assert!(matches!(
        from_cdr::<Clock>(&[0, 1, 0, 0, 1]),
        Err(CdrError::Body { .. })
    ));
    // Big-endian CDR from another vendor decodes too.
    let be = [0, 0, 0, 0, 0, 0, 0, 3, 0, 0, 0, 4];
    assert_eq!(
        from_cdr::<Clock>(&be).unwrap().clock,
        Time { sec: 3, nanosec: 4 }
    );
}

#[test]
fn time_conversions() {
    assert_eq!(
        Time::from_nanos(1_500_000_000),
        Time {
            sec: 1,
            nanosec: 500_000_000
        }
    );
    assert_eq!(
        Time::from_nanos(-1),
        Time {
            sec: -1,
            nanosec: 999_999_999
        }
    );
    assert_eq!(Time::from_nanos(-1).to_nanos(), -1);
    assert_eq!(
        Time::from_secs_f64(0.05),
        Time {
            sec: 0,
            nanosec: 50_000_000
        }
    );
    assert_eq!(Time::from_secs_f64(f64::NAN), Time::default());
    assert_eq!(Time::from_nanos(i64::MAX).sec, i32::MAX);
    assert!(
        (Time {
            sec: 2,
            nanosec: 250_000_000
        }
        .to_secs_f64()
            - 2.25)
            .abs()
            < 1e-12
    );
}
