//! Cross-module tests of the 2D mobile agent world (issue 3, "Must show" 1-3):
//! the generator against the authors' datasets, the obstacle property test, determinism.

use std::path::PathBuf;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tglean_rs::world::mobile2d::{
    distance_to_obstacle, from_polar, Mobile2D, AGENT_RADIUS, WORKSPACE,
};
use tglean_rs::world::mobile2d_dataset::{dataset, Dataset, DATASET_NAMES, DIMS};

/// The authors' data directory: `$TGLEAN_DATA_DIR` or `../shared/data/tglean-2dagent` next to
/// the repository root (the layout of /work).
fn authors_dir() -> PathBuf {
    if let Ok(d) = std::env::var("TGLEAN_DATA_DIR") {
        return PathBuf::from(d);
    }
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data/tglean-2dagent")
}

/// The authors' `2dagent_<name>.npy`, or `None` (with a printed reason) when it is absent.
fn load_authors(name: &str) -> Option<Dataset> {
    let path = authors_dir().join(format!("2dagent_{name}.npy"));
    let Ok(bytes) = std::fs::read(&path) else {
        eprintln!(
            "SKIPPED: authors' data {} not found (set TGLEAN_DATA_DIR)",
            path.display()
        );
        return None;
    };
    let npy = npyz::NpyFile::new(&bytes[..]).expect("readable npy");
    let shape: Vec<usize> = npy.shape().iter().map(|&s| s as usize).collect();
    assert_eq!(shape.len(), 3, "{name}: shape {shape:?}");
    assert_eq!(shape[2], DIMS);
    let data: Vec<f64> = npy.into_vec().expect("f64 data");
    Some(Dataset {
        sequences: shape[0],
        steps: shape[1],
        data,
    })
}

fn position(d: &Dataset, s: usize, t: usize) -> [f64; 2] {
    let r = d.row(s, t);
    from_polar([r[0], r[1]])
}

fn pos_error(a: &Dataset, b: &Dataset, s: usize, t: usize) -> f64 {
    let (p, q) = (position(a, s, t), position(b, s, t));
    (p[0] - q[0]).hypot(p[1] - q[1])
}

/// Arrival step: the argmax of the distal marker (None when the marker is all zero).
fn arrival(d: &Dataset, s: usize) -> Option<usize> {
    let (mut best, mut at) = (0.0, None);
    for t in 0..d.steps {
        let m = d.row(s, t)[4];
        if m > best {
            best = m;
            at = Some(t);
        }
    }
    at
}

/// Checks the reaching rows `0..n` of a set: max position error <= 0.011 over all steps,
/// arrival within 1 step, the same goal dims. Returns (worst error, worst arrival difference).
fn check_reaching(name: &str, n: usize) -> Option<(f64, i64)> {
    let theirs = load_authors(name)?;
    let ours = dataset(name, 0).unwrap();
    assert_eq!(ours.shape(), theirs.shape(), "{name}");
    let (mut worst, mut worst_dt) = (0.0f64, 0i64);
    for s in 0..n {
        let err = (0..ours.steps)
            .map(|t| pos_error(&ours, &theirs, s, t))
            .fold(0.0, f64::max);
        let (ta, tb) = (arrival(&ours, s), arrival(&theirs, s));
        let (ta, tb) = (
            ta.expect("we arrive") as i64,
            tb.expect("they arrive") as i64,
        );
        assert!(err <= 0.011, "{name} row {s}: max position error {err}");
        assert!((ta - tb).abs() <= 1, "{name} row {s}: arrival {ta} vs {tb}");
        for t in 0..ours.steps {
            assert_eq!(
                ours.row(s, t)[2..4],
                theirs.row(s, t)[2..4],
                "{name} {s} {t}"
            );
        }
        worst = worst.max(err);
        worst_dt = worst_dt.max((ta - tb).abs());
    }
    eprintln!("{name}: {n} reaching rows, worst max position error {worst:.3e}, worst arrival difference {worst_dt}");
    Some((worst, worst_dt))
}

#[test]
fn reaching_rows_match_the_authors_a_and_lr() {
    check_reaching("a", 25);
    check_reaching("lr", 25);
}

#[test]
fn derived_sets_match_the_authors() {
    check_reaching("ar", 25);
    check_reaching("lr2", 13);
    check_reaching("lr4", 7);
    check_reaching("lr8", 4);
}

#[test]
fn cycling_rows_match_the_authors() {
    let Some(theirs) = load_authors("a") else {
        return;
    };
    let ours = dataset("a", 0).unwrap();
    for s in [25, 26] {
        let category = theirs.row(s, 0)[3];
        assert_eq!(ours.row(s, 0)[3], category, "row {s}: category");
        // Side: the side of the obstacle passed first (x at step 21, the via point).
        let side = |d: &Dataset| position(d, s, 21)[0] < 0.5;
        assert_eq!(side(&ours), side(&theirs), "row {s}: side");
        // Direction: sign of the angle swept about the obstacle centre.
        let swept = |d: &Dataset| {
            let ang = |t| {
                let p = position(d, s, t);
                (p[1] - 0.5).atan2(p[0] - 0.5)
            };
            (21..d.steps - 1)
                .map(|t| {
                    let da = ang(t + 1) - ang(t);
                    (da + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI)
                        - std::f64::consts::PI
                })
                .sum::<f64>()
        };
        let (a, b) = (swept(&ours), swept(&theirs));
        assert!(a * b > 0.0 && a.abs() > 6.0, "row {s}: swept {a} vs {b}");
        let mse = (0..ours.steps)
            .map(|t| pos_error(&ours, &theirs, s, t).powi(2))
            .sum::<f64>()
            / ours.steps as f64;
        let rms = mse.sqrt();
        eprintln!(
            "a row {s} (category {category}): RMS position error {rms:.3e}, swept {a:.3} rad"
        );
        assert!(rms <= 0.03, "row {s}: RMS {rms}");
        assert!((0..ours.steps).all(|t| ours.row(s, t)[4] == 0.0));
    }
}

/// Issue "Must show" 2: random commands for many steps never put the agent into the obstacle
/// (nor out of the workspace), and rapier's body follows the agent.
#[test]
fn agent_never_enters_the_obstacle() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut world = Mobile2D::new();
    let mut collisions = 0;
    for step in 0..20_000 {
        if step % 2000 == 0 {
            // Restart next to the obstacle, where contacts are frequent.
            let x = rng.random_range(0.3..0.7);
            let y = if rng.random_bool(0.5) { 0.45 } else { 0.55 };
            world.reset([x, y], 0.0).unwrap();
        }
        match rng.random_range(0..3) {
            0 => {
                let h = rng.random_range(-10.0..10.0);
                let v = rng.random_range(0.0..0.08);
                world.step_heading(h, v).unwrap();
            }
            1 => {
                let target = [rng.random_range(0.0..=1.0), rng.random_range(0.0..=1.0)];
                world.step_toward(target, 0.025).unwrap();
            }
            _ => {
                // Aim at a point of the obstacle with a long step.
                let target = [rng.random_range(0.35..0.65), rng.random_range(0.475..0.525)];
                world.step_toward(target, 0.2).unwrap();
            }
        }
        collisions += world.collided() as usize;
        let p = world.position();
        let d = distance_to_obstacle(p);
        assert!(
            d >= AGENT_RADIUS - 1e-5,
            "step {step}: agent at {p:?} is {d} from the obstacle"
        );
        assert!(
            p.iter()
                .all(|&c| (AGENT_RADIUS - 1e-5..=WORKSPACE - AGENT_RADIUS + 1e-5).contains(&c)),
            "step {step}: agent left the workspace: {p:?}"
        );
        let b = world.body_position();
        assert!((b[0] - p[0]).abs() < 1e-6 && (b[1] - p[1]).abs() < 1e-6);
    }
    eprintln!("property test: 20000 random steps, {collisions} blocked by the world");
    assert!(
        collisions > 100,
        "the test must exercise contacts: {collisions}"
    );
}

fn bytes(d: &Dataset) -> Vec<u8> {
    d.data.iter().flat_map(|v| v.to_le_bytes()).collect()
}

/// Issue "Must show" 3: same seed, same bytes.
#[test]
fn generation_is_deterministic() {
    for name in DATASET_NAMES {
        let (a, b) = (dataset(name, 3).unwrap(), dataset(name, 3).unwrap());
        assert!(bytes(&a) == bytes(&b), "{name}: not deterministic");
        assert!(a.data.iter().all(|v| v.is_finite()), "{name}");
    }
    for name in ["gi_reach", "gi_cycle", "gi_composite", "gi_composite_long"] {
        let (a, b) = (dataset(name, 1).unwrap(), dataset(name, 2).unwrap());
        assert!(bytes(&a) != bytes(&b), "{name}: the seed must matter");
    }
    // The world itself: the same commands give the same positions.
    let run = || {
        let mut w = Mobile2D::new();
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for _ in 0..500 {
            let t = [rng.random_range(0.0..=1.0), rng.random_range(0.0..=1.0)];
            w.step_toward(t, 0.05).unwrap();
        }
        w.history().to_vec()
    };
    assert_eq!(run(), run());
}

#[test]
fn goal_inference_sets_look_right() {
    let reach = dataset("gi_reach", 0).unwrap();
    assert!(position(&reach, 0, 20)[0] < 0.5 && position(&reach, 1, 20)[0] > 0.5);
    for s in 0..2 {
        assert_eq!(reach.row(s, 0)[3], 1.0);
        let gx = reach.row(s, 0)[2];
        let off_grid = ((gx - 0.2) / 0.025 - ((gx - 0.2) / 0.025).round()).abs() * 0.025;
        assert!(off_grid >= 0.004, "untrained goal {gx}");
    }
    let cyc = dataset("gi_cycle", 0).unwrap();
    assert_eq!(cyc.row(0, 0)[3], 0.0);
    assert_eq!(cyc.row(1, 0)[3], -1.0);
    let comp = dataset("gi_composite", 0).unwrap();
    let cats: Vec<f64> = (0..comp.steps).map(|t| comp.row(0, t)[3]).collect();
    let first = |c: f64| cats.iter().position(|&v| v == c);
    let (cw, ccw, reach_at) = (first(0.0), first(-1.0), first(1.0));
    assert!(cw < ccw && ccw < reach_at, "{cw:?} {ccw:?} {reach_at:?}");
    assert!(
        arrival(&comp, 0).is_some(),
        "the composite ends with a reach"
    );
    // the long composite: the same first legs (but the marker, a Gaussian about the arrival),
    // a ccw leg longer by a lap, the same reach goal
    let long = dataset("gi_composite_long", 0).unwrap();
    let leg = |d: &Dataset, c: f64| (0..d.steps).filter(|&t| d.row(0, t)[3] == c).count();
    for t in 0..ccw.unwrap() + leg(&comp, -1.0) {
        assert_eq!(long.row(0, t)[..4], comp.row(0, t)[..4], "step {t}");
    }
    assert!(leg(&long, -1.0) >= leg(&comp, -1.0) + 40);
    assert_eq!(
        long.row(0, long.steps - 1)[2],
        comp.row(0, comp.steps - 1)[2]
    );
    assert!(arrival(&long, 0).is_some());
}
