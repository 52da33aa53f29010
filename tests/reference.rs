//! The forward pass against the authors' checkpoint and its exact outputs (eps = 0): every array
//! of ../shared/reference/libpvrnn-2dagent_1bc/outputs_eps0 to max abs error 1e-5, except that a
//! sigma above 1 is compared relative to its size (1e-5 * |sigma|): the layer-1 prior sigma
//! reaches 36, where one f32 ulp is 3.8e-6 and the reference's own f32 result differs from exact
//! arithmetic by 3.2e-5 (measured: sequence 19, step 2, unit 0).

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

fn compare(dir: &Path, name: &str, ours: &[f32], shape: &[usize]) -> f64 {
    let (s, theirs) = npy(&dir.join(format!("{name}.npy")));
    assert_eq!(s, shape, "{name}: shape");
    let scaled = name.contains("sigma");
    let (mut abs, mut err) = (0.0f64, 0.0f64);
    for (a, b) in ours.iter().zip(&theirs) {
        let e = (a - b).abs() as f64;
        abs = abs.max(e);
        err = err.max(if scaled {
            e / (b.abs() as f64).max(1.0)
        } else {
            e
        });
    }
    eprintln!("{name:24} max abs err {abs:.2e}  (judged {err:.2e})");
    err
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
    for (mode, g, with_q) in [("post", &post, true), ("prior", &prior, false)] {
        worst = worst.max(compare(&out, &format!("{mode}_x"), &g.x, &[n, t, 5]));
        worst = worst.max(compare(&out, &format!("{mode}_sm"), &g.sm, &[n, t, 50]));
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
                worst = worst.max(compare(&out, &file, ours, &[n, t, width]));
            }
        }
    }
    assert!(worst <= 1e-5, "max abs error {worst:.3e} > 1e-5");
}
