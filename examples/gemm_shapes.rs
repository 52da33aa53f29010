//! Times the engine's GEMM shapes with the tiled kernel and the packing GEMM.
use std::time::Instant;
use tglean_rs::pvrnn::gemm::{gemm_f32, Strided};
use tglean_rs::pvrnn::Real;

fn main() {
    let shapes: &[(&str, usize, usize, usize, bool)] = &[
        ("fwd zd", 1890, 6, 60, false),
        ("fwd top", 1890, 40, 60, false),
        ("fwd prior", 1890, 60, 6, false),
        ("fwd rec", 27, 60, 60, false),
        ("fwd out", 1890, 60, 50, false),
        ("bwd gd0", 1890, 50, 60, false),
        ("bwd dz", 1890, 60, 6, false),
        ("bwd gd_above", 1890, 60, 40, false),
        ("plan rec l1", 1, 60, 60, false),
        ("plan zd", 70, 6, 60, false),
        ("plan top", 70, 40, 60, false),
        ("plan prior", 70, 60, 6, false),
        ("plan out", 70, 60, 50, false),
        ("plan gd0", 70, 50, 60, false),
        ("plan dz", 70, 60, 6, false),
        ("plan gd_above", 70, 60, 40, false),
        ("plan gprev", 70, 6, 60, false),
        ("plan rec l2", 1, 40, 40, false),
        ("plan rec l3", 1, 20, 20, false),
        ("plan32 rec", 32, 60, 60, false),
        ("plan32 zd", 2240, 6, 60, false),
        ("plan32 prior", 2240, 60, 6, false),
        ("plan32 out", 2240, 60, 50, false),
        ("plan32 gprev", 2240, 6, 60, false),
        ("atb Wout", 50, 1890, 60, true),
        ("atb Wdd", 60, 1890, 60, true),
        ("atb Wzd", 60, 1890, 6, true),
        ("atb Wmu", 6, 1890, 60, true),
        ("atb Wtop", 60, 1890, 40, true),
    ];
    for &(name, m, k, n, t) in shapes {
        let x: Vec<f32> = (0..m * k).map(|i| (i % 7) as f32 * 0.1).collect();
        let w: Vec<f32> = (0..k * n).map(|i| (i % 5) as f32 * 0.1).collect();
        let mut y = vec![0.0f32; m * n];
        let xs = if t {
            Strided {
                data: &x[..],
                rs: 1,
                cs: m,
            }
        } else {
            Strided {
                data: &x[..],
                rs: k,
                cs: 1,
            }
        };
        let reps = (2_000_000_000 / (m * k * n).max(1)).clamp(20, 200_000);
        let t0 = Instant::now();
        for _ in 0..reps {
            gemm_f32(m, k, n, xs, &w, 1.0, &mut y);
        }
        let a = t0.elapsed().as_secs_f64() / reps as f64;
        let t0 = Instant::now();
        for _ in 0..reps {
            f32::gemm_packed(m, k, n, xs, &w, 1.0, &mut y);
        }
        let b = t0.elapsed().as_secs_f64() / reps as f64;
        let gf = 2.0 * (m * k * n) as f64 / 1e9;
        println!("{name:14} {m:5}x{k:5}x{n:3}  tiled {:8.3} us ({:5.1} GF/s)  packed {:8.3} us ({:5.1} GF/s)", a * 1e6, gf / a, b * 1e6, gf / b);
    }
}
