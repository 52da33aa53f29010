//! The forward pass against the authors' checkpoint and its exact outputs (eps = 0): every array
//! of ../shared/reference/libpvrnn-2dagent_1bc/outputs_eps0 to max abs error 1e-5 (measured:
//! 3.0e-6 at worst, the prior-mode layer-2 d), and the posterior recursion bit for bit: d and
//! mu_q of every layer at every step equal the reference's exactly. That holds because this
//! crate computes tanh as the authors' library does (Eigen's rational approximation with FMA,
//! `pvrnn/fastmath.rs`), each matrix product as one FMA chain over k in order, and eq. 3's input
//! in their order of summation (`elementwise::leaky_step`). What still differs by an ulp or two:
//! the prior's outputs (their product rounds the rows beyond a multiple of 4 without FMA), exp
//! (theirs is libm's), and so the prior-mode trajectories.

use std::path::{Path, PathBuf};

use tglean_rs::checkpoint::libpvrnn;
use tglean_rs::config::NetworkConfig;
use tglean_rs::pvrnn::generate;

fn reference_dir() -> Option<PathBuf> {
    let d = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/reference/libpvrnn-2dagent_1bc");
    if d.is_dir() {
        Some(d)
    } else {
        eprintln!(
            "SKIPPED: ../shared/reference/libpvrnn-2dagent_1bc is absent (a user's fresh clone)"
        );
        None
    }
}

fn npy(path: &Path) -> (Vec<usize>, Vec<f32>) {
    let f = std::fs::File::open(path).unwrap();
    let n = npyz::NpyFile::new(f).unwrap();
    let shape = n.shape().iter().map(|&s| s as usize).collect();
    (shape, n.into_vec::<f32>().unwrap())
}

/// Max abs error of `ours` against the reference array `name`, and how many values differ.
fn compare(dir: &Path, name: &str, ours: &[f32], shape: &[usize]) -> (f64, usize) {
    let (s, theirs) = npy(&dir.join(format!("{name}.npy")));
    assert_eq!(s, shape, "{name}: shape");
    assert_eq!(ours.len(), theirs.len(), "{name}: length");
    let mut abs = 0.0f64;
    let mut differ = 0;
    for (a, b) in ours.iter().zip(&theirs) {
        abs = abs.max((a - b).abs() as f64);
        differ += usize::from(a.to_bits() != b.to_bits());
    }
    eprintln!(
        "{name:24} max abs err {abs:.2e}  values differing {differ} of {}",
        theirs.len()
    );
    (abs, differ)
}

#[test]
fn posterior_and_prior_generation_reproduce_the_reference() {
    let Some(dir) = reference_dir() else { return };
    let net = libpvrnn::load(&dir.join("parameters"), NetworkConfig::experiment1()).unwrap();
    let out = dir.join("outputs_eps0");
    let (n, t) = (27, 70);
    let post = generate::posterior(&net, 0.0, 0).unwrap();
    let prior = generate::prior(&net, t, n, 0.0, 0).unwrap();
    let mut worst = 0.0f64;
    let mut inexact = Vec::new();
    for (mode, g, with_q) in [("post", &post, true), ("prior", &prior, false)] {
        worst = worst.max(compare(&out, &format!("{mode}_x"), &g.x, &[n, t, 5]).0);
        worst = worst.max(compare(&out, &format!("{mode}_sm"), &g.sm, &[n, t, 50]).0);
        for (l, lay) in g.layers.iter().enumerate() {
            let (d, z) = (net.arch.layers[l].d, net.arch.layers[l].z);
            let mut arrays = vec![
                ("d", &lay.d, d),
                ("mup", &lay.mu_p, z),
                ("sigmap", &lay.sigma_p, z),
            ];
            if with_q {
                arrays.extend([("muq", &lay.mu_q, z), ("sigmaq", &lay.sigma_q, z)]);
            }
            for (name, ours, width) in arrays {
                let file = format!("{mode}_layer{}_{name}", l + 1);
                let (abs, differ) = compare(&out, &file, ours, &[n, t, width]);
                worst = worst.max(abs);
                if with_q && (name == "d" || name == "muq") && differ > 0 {
                    inexact.push(format!("{file} ({differ} values)"));
                }
            }
        }
    }
    assert!(worst <= 1e-5, "max abs error {worst:.3e} > 1e-5");
    assert!(
        inexact.is_empty(),
        "the posterior recursion is no longer bit-identical to the reference: {inexact:?}"
    );
}
