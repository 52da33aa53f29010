//! Experiment 2 world: teacher success (issue 6 must-show 1) and physics sanity (must-show 5).
//! Run with `cargo test --release --test humanoid -- --nocapture` to see the generator report.

use std::sync::OnceLock;

use tglean_rs::world::humanoid::dataset::{generate, Dataset, GenConfig, N_DIMS, REST_SPEED};
use tglean_rs::world::humanoid::robot::{
    forward_kinematics, JOINTS, LEFT_ARM, N_CMD, N_JOINTS, RIGHT_ARM, WRIST_YAW,
};
use tglean_rs::world::humanoid::scene::{rest_z_table, GOAL_X};
use tglean_rs::world::humanoid::sim::HOME;
use tglean_rs::world::humanoid::teacher::{
    run_episode, APPROACH_END, LIFT_END, SEQ_LEN, SWING_CARRY_END, SWING_PP, SWING_XY,
    WRIST_YAW_CARRY,
};
use tglean_rs::world::humanoid::{Goal, HumanoidWorld, WorldConfig};
use tglean_rs::Error;

/// 48 place + 12 swing trajectories, seed 7 (a subset of the full 120 + 80, for test time).
fn dataset() -> &'static Dataset {
    static DS: OnceLock<Dataset> = OnceLock::new();
    DS.get_or_init(|| {
        let t0 = std::time::Instant::now();
        let ds = generate(&GenConfig {
            seed: 7,
            n_place: 48,
            n_swing: 12,
            ..Default::default()
        })
        .expect("generate");
        eprintln!("generated 60 trajectories in {:?}", t0.elapsed());
        eprint!("{}", ds.report());
        ds
    })
}

#[test]
fn teacher_places_within_2cm_and_swings_keep_the_grasp() {
    let ds = dataset();
    let r = ds.report();
    assert_eq!(r.n_place, 48);
    assert!(
        r.place_rate() >= 0.95,
        "place success {:.3} < 0.95:\n{r}",
        r.place_rate()
    );
    assert_eq!(
        r.swing_ok, r.n_swing,
        "every swing must keep the grasp:\n{r}"
    );
    // the report lists exactly the failures
    assert_eq!(
        r.failures.len(),
        (r.n_place - r.place_ok) + (r.n_swing - r.swing_ok)
    );
}

/// Rows 0-2 hold home (the teacher's timing) and no joint turns by more than 0.4 rad in one
/// 0.1 s step anywhere (0.27 on this set; 0.42 before the arms kept one IK branch, when an arm
/// switching branch swung through). The session 1-5 teacher sent the full approach posture at
/// t = 1 (a wrapped `t - 2`), a 0.4 rad mean jerk of every trajectory that the trained networks
/// learned and that knocked the object over in closed-loop runs; and it switched the put-down
/// wrist constraint on in one step (0.70 rad).
#[test]
fn teacher_starts_at_home_and_moves_smoothly() {
    let ds = dataset();
    let mut worst: f64 = 0.0;
    for t in &ds.trajectories {
        for k in 0..2 {
            assert_eq!(&t.episode.targets[k][..], &HOME[..N_CMD], "target {k}");
        }
        for row in &t.raw[..3] {
            for j in 0..N_CMD {
                assert!((row[j] - HOME[j]).abs() < 0.01, "row {row:?}");
            }
        }
        for w in t.raw.windows(2) {
            for (a, b) in w[0][..N_CMD].iter().zip(&w[1][..N_CMD]) {
                worst = worst.max((b - a).abs());
            }
        }
    }
    eprintln!("largest joint change in one step: {worst:.3} rad");
    assert!(worst < 0.4, "a joint turned {worst:.3} rad in one step");
}

/// Every swing happens about the same point (rows after the carry): the object stays within
/// 2 cm of [`SWING_XY`] in (x, y) and goes up and down by about [`SWING_PP`], wherever it
/// started; each swinging phase's joint angles agree with those of another swing from a
/// different start (the spec's swing metric compares with the closest teaching swing), and
/// with every other swing's (one IK branch: one swing posture).
#[test]
fn every_swing_is_about_the_same_point() {
    let ds = dataset();
    let swings: Vec<_> = ds
        .trajectories
        .iter()
        .filter(|t| matches!(t.outcome.goal, Goal::Swing))
        .collect();
    assert_eq!(swings.len(), 12);
    let rows = SWING_CARRY_END + 1..SEQ_LEN;
    for t in &swings {
        let obs = &t.episode.observations[rows.clone()];
        let (mut zlo, mut zhi) = (f64::INFINITY, f64::NEG_INFINITY);
        for o in obs {
            let p = o.object_position;
            let d = (p[0] - SWING_XY[0]).hypot(p[1] - SWING_XY[1]);
            assert!(
                d < 0.02,
                "start {:?}: object {p:?} is {d:.3} m from the swing point",
                t.episode.object_start
            );
            zlo = zlo.min(p[2]);
            zhi = zhi.max(p[2]);
        }
        let pp = zhi - zlo;
        assert!(
            (0.7 * SWING_PP..1.3 * SWING_PP).contains(&pp),
            "start {:?}: swing {pp:.3} m peak to peak",
            t.episode.object_start
        );
    }
    // the joints of the swinging phase: each swing's RMS difference to the closest other one
    // (what the spec's metric compares with) and to the farthest, in rad. Every arm swings in
    // the same IK branch, so the farthest is close too.
    let rms = |a: &[[f64; N_DIMS]], b: &[[f64; N_DIMS]]| {
        let mut ss = 0.0;
        for r in rows.clone() {
            for j in 0..N_CMD {
                ss += (a[r][j] - b[r][j]).powi(2);
            }
        }
        (ss / (rows.len() * N_CMD) as f64).sqrt()
    };
    let (mut worst, mut farthest): (f64, f64) = (0.0, 0.0);
    for (i, a) in swings.iter().enumerate() {
        let others: Vec<f64> = swings
            .iter()
            .enumerate()
            .filter(|(k, _)| *k != i)
            .map(|(_, b)| rms(&a.raw, &b.raw))
            .collect();
        worst = worst.max(others.iter().copied().fold(f64::INFINITY, f64::min));
        farthest = farthest.max(others.iter().copied().fold(0.0, f64::max));
    }
    eprintln!(
        "RMS joint difference of a swinging phase: to the closest other at most {worst:.4} rad, \
         to the farthest {farthest:.4} rad"
    );
    assert!(
        worst < 0.05,
        "a swinging phase is {worst:.4} rad RMS from every other"
    );
    assert!(
        farthest < 0.15,
        "two swinging phases are {farthest:.4} rad RMS apart (two IK branches?)"
    );
}

/// The arms keep one IK branch: both wrists' yaw has the carry yaw's sign above the object (end
/// of the approach) and at the top of the lift, and teaching trajectories from nearby object
/// positions (within 3 cm) stay close from home to the top of the lift (left to the solver, the
/// arm on the object's side took the mirrored branch, and nearby starts ended up to 1.5 rad
/// apart before the lift and 2.1 rad in it).
#[test]
fn the_arms_keep_one_ik_branch() {
    let ds = dataset();
    // targets[k] is the command of step k + 1: steps 1 to the top of the lift
    let rows = 0..LIFT_END;
    for t in &ds.trajectories {
        for step in [APPROACH_END, LIFT_END] {
            let q = &t.episode.targets[step - 1];
            for arm in [LEFT_ARM, RIGHT_ARM] {
                assert!(
                    q[arm + WRIST_YAW] * WRIST_YAW_CARRY > 0.0,
                    "start {:?}: wrist yaw {:.2} at step {step} is in the mirrored branch",
                    t.episode.object_start,
                    q[arm + WRIST_YAW]
                );
            }
        }
    }
    let (mut pairs, mut worst): (usize, f64) = (0, 0.0);
    for (i, a) in ds.trajectories.iter().enumerate() {
        for b in &ds.trajectories[i + 1..] {
            let (sa, sb) = (a.episode.object_start, b.episode.object_start);
            if (sa[0] - sb[0]).hypot(sa[1] - sb[1]) > 0.03 {
                continue;
            }
            pairs += 1;
            for r in rows.clone() {
                for j in 0..N_CMD {
                    worst = worst.max((a.episode.targets[r][j] - b.episode.targets[r][j]).abs());
                }
            }
        }
    }
    eprintln!(
        "{pairs} pairs of starts within 3 cm: targets up to the lift's top at most \
         {worst:.3} rad apart"
    );
    assert!(pairs >= 10, "only {pairs} nearby pairs");
    assert!(worst < 0.5, "nearby starts are {worst:.3} rad apart");
}

#[test]
fn dataset_rows_have_the_documented_layout_and_scale_into_range() {
    let ds = dataset();
    for t in &ds.trajectories {
        assert_eq!(t.raw.len(), SEQ_LEN);
        let g = t.outcome.goal.vector();
        for row in &t.raw {
            assert_eq!(&row[16..19], &g[..]);
            let s = ds.scaling.scale(row);
            assert!(s.iter().all(|v| (-1.0..=1.0).contains(v)), "{s:?}");
            let back = ds.scaling.unscale(&s);
            for k in 0..N_DIMS {
                assert!((back[k] - row[k]).abs() < 1e-9);
            }
        }
        match t.outcome.goal {
            Goal::Place(_) if t.outcome.success => {
                let ts = t.distal_step.expect("distal step");
                assert!((t.raw[ts][19] - 0.7979).abs() < 1e-3);
                let peak = t.raw.iter().map(|r| r[19]).fold(0.0, f64::max);
                assert!((peak - t.raw[ts][19]).abs() < 1e-12);
            }
            Goal::Swing => assert!(t.raw.iter().all(|r| r[19] == 0.0)),
            _ => {}
        }
    }
}

#[test]
fn joint_limits_hold_in_all_trajectories_and_under_extreme_targets() {
    let tol = 0.02;
    for t in &dataset().trajectories {
        for o in &t.episode.observations {
            for (i, q) in o.joints.iter().enumerate() {
                let [lo, hi] = JOINTS[i].limits;
                assert!(*q >= lo - tol && *q <= hi + tol, "{} = {q}", JOINTS[i].name);
            }
        }
    }
    // drive every joint far beyond its limits (targets are clamped, motors slam into the
    // limit): rapier's limits are stiff constraints that may overshoot briefly by up to about 4 degrees (measured 0.07 rad)
    let tol = 0.1;
    let mut w = HumanoidWorld::new(WorldConfig::default(), [0.3, 0.0], Goal::Swing).unwrap();
    for sign in [1.0, -1.0] {
        let tgt: Vec<f64> = JOINTS[..N_CMD]
            .iter()
            .map(|d| {
                if sign > 0.0 {
                    d.limits[1] + 2.0
                } else {
                    d.limits[0] - 2.0
                }
            })
            .collect();
        for _ in 0..15 {
            w.step(&tgt).unwrap();
            let q = w.joint_angles();
            for i in 0..N_JOINTS {
                let [lo, hi] = JOINTS[i].limits;
                assert!(
                    q[i] >= lo - tol && q[i] <= hi + tol,
                    "{} = {}",
                    JOINTS[i].name,
                    q[i]
                );
            }
        }
    }
}

#[test]
fn object_never_passes_through_table_or_hands() {
    // contacts are soft: a squeezing hand sinks a few millimetres into the 7 cm cylinder (the
    // paddle is 2.5 cm thick); "passing through" would be centimetres
    let worst = dataset()
        .trajectories
        .iter()
        .map(|t| t.episode.diagnostics.max_hand_penetration)
        .fold(0.0, f64::max);
    eprintln!("worst hand penetration {:.1} mm", 1000.0 * worst);
    for t in &dataset().trajectories {
        let d = t.episode.diagnostics;
        assert!(
            d.max_hand_penetration < 0.01,
            "#{}: hand {:?}",
            t.outcome.index,
            d
        );
        assert!(
            d.max_surface_penetration < 0.004,
            "#{}: surface {:?}",
            t.outcome.index,
            d
        );
        for o in &t.episode.observations {
            // the centre never sinks below its resting height on the table
            assert!(o.object_position[2] > rest_z_table() - 0.005);
        }
    }
}

#[test]
fn a_released_object_comes_to_rest() {
    let (mut checked, mut nudged) = (0, 0);
    for t in &dataset().trajectories {
        if let (Goal::Place(_), Some(ts)) = (t.outcome.goal, t.distal_step) {
            let obs = &t.episode.observations;
            let rest = obs[ts].object_position;
            let mut moved = false;
            for o in &obs[ts..] {
                assert!(!o.grasped);
                let d: f64 = (0..3)
                    .map(|k| (o.object_position[k] - rest[k]).powi(2))
                    .sum();
                // a hand opening after the first rest may nudge it (seen: 2.2 mm at 1.7 cm/s,
                // trajectory #18 of this seed), never more
                assert!(d.sqrt() < 0.005, "#{} moved {d:.4} m", t.outcome.index);
                moved |= o.object_speed >= REST_SPEED;
            }
            for o in &obs[obs.len() - 10..] {
                assert!(
                    o.object_speed < REST_SPEED,
                    "#{} not at rest",
                    t.outcome.index
                );
            }
            if moved {
                eprintln!("#{} nudged after its first rest", t.outcome.index);
                nudged += 1;
            }
            assert!((rest[0] - GOAL_X).abs() < 0.03);
            checked += 1;
        }
    }
    assert!(checked >= 40);
    assert!(nudged <= 2, "{nudged} of {checked} nudged after rest");
    // an untouched object on the table stays put
    let mut w = HumanoidWorld::new(WorldConfig::default(), [0.2, -0.1], Goal::Swing).unwrap();
    for _ in 0..20 {
        w.step(&HOME[..N_CMD]).unwrap();
    }
    let o = w.observe();
    assert!((o.object_position[0] - 0.2).abs() < 1e-3 && (o.object_position[1] + 0.1).abs() < 1e-3);
    assert!(o.object_speed < 1e-3);
}

#[test]
fn same_seed_same_trajectory_bytes() {
    let run = |threads| {
        generate(&GenConfig {
            seed: 3,
            n_place: 2,
            n_swing: 1,
            threads,
            ..Default::default()
        })
        .unwrap()
        .raw_flat()
        .iter()
        .map(|v| v.to_bits())
        .collect::<Vec<u64>>()
    };
    let a = run(1);
    assert_eq!(a, run(2));
    assert_eq!(a.len(), 3 * SEQ_LEN * N_DIMS);
    let other = generate(&GenConfig {
        seed: 4,
        n_place: 2,
        n_swing: 1,
        ..Default::default()
    })
    .unwrap()
    .raw_flat();
    assert_ne!(a, other.iter().map(|v| v.to_bits()).collect::<Vec<u64>>());
}

#[test]
fn simulated_links_match_the_kinematic_model() {
    let mut w = HumanoidWorld::new(WorldConfig::default(), [0.3, 0.0], Goal::Place(0.0)).unwrap();
    let ep = run_episode(&mut w).unwrap();
    assert_eq!(ep.observations.len(), SEQ_LEN);
    let q = w.joint_angles();
    let fk = forward_kinematics(&q);
    for (i, pose) in fk.iter().enumerate() {
        let sim = w.link_pose(i);
        let d = (pose.translation.vector - sim.translation.vector).norm();
        assert!(d < 1e-4, "link {i}: {d}");
        assert!(pose.rotation.angle_to(&sim.rotation) < 1e-3);
    }
}

#[test]
fn head_tracks_the_object() {
    let mut w = HumanoidWorld::new(WorldConfig::default(), [0.4, 0.15], Goal::Swing).unwrap();
    for _ in 0..10 {
        w.step(&HOME[..N_CMD]).unwrap();
    }
    let q = w.joint_angles();
    let head = w.link_pose(15);
    let look = head.rotation * nalgebra::Vector3::x();
    let to_obj = (w.object_pose().translation.vector - head.translation.vector).normalize();
    assert!(look.dot(&to_obj) > 0.999, "pan {} tilt {}", q[14], q[15]);
    // moving the object's start moves the head angles
    let w2 = HumanoidWorld::new(WorldConfig::default(), [0.4, -0.15], Goal::Swing).unwrap();
    let mut w2 = w2;
    w2.step(&HOME[..N_CMD]).unwrap();
    assert!(w2.observe().head[0] < -0.1 && w.observe().head[0] > 0.1);
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let mut w = HumanoidWorld::new(WorldConfig::default(), [0.3, 0.0], Goal::Swing).unwrap();
    assert!(matches!(w.step(&[0.0; 13]), Err(Error::Shape { .. })));
    let mut t = HOME[..N_CMD].to_vec();
    t[3] = f64::NAN;
    assert!(matches!(w.step(&t), Err(Error::NonFinite { .. })));
    assert!(matches!(
        HumanoidWorld::new(WorldConfig::default(), [0.9, 0.0], Goal::Swing),
        Err(Error::OutOfRange { .. })
    ));
    assert!(matches!(
        HumanoidWorld::new(WorldConfig::default(), [0.3, f64::NAN], Goal::Swing),
        Err(Error::NonFinite { .. })
    ));
    assert!(matches!(
        HumanoidWorld::new(WorldConfig::default(), [0.3, 0.0], Goal::Place(1.5)),
        Err(Error::OutOfRange { .. })
    ));
    // the world is still usable after rejected input
    w.step(&HOME[..N_CMD]).unwrap();
}
