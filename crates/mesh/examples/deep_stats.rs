//! Which blocks of a bare-position XYZ file's field (`ooze mesh FILE -r R -l L -c C -t T`'s
//! field) the deep pass finds deep: `cargo run --release -p ooze-mesh --example deep_stats --
//! FILE.xyz R L C T [isotropic]`. Prints the active and deep blocks and, for the particle
//! blocks, the smallest field value.
use ooze_kernels::KernelKind;
use ooze_mesh::{AnisotropyParams, FieldInput};

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let bytes = std::fs::read(&a[0]).unwrap();
    let pos: Vec<[f32; 3]> = bytes
        .chunks_exact(12)
        .map(|c| [0, 1, 2].map(|k| f32::from_le_bytes(c[4 * k..4 * k + 4].try_into().unwrap())))
        .collect();
    let p: Vec<f32> = a[1..5].iter().map(|s| s.parse().unwrap()).collect();
    let (r, l, c, t) = (p[0], p[1], p[2], p[3]);
    let (dx, h, cell) = (2.0 * r, l * r, c * r);
    let mass = 1000.0 * dx * dx * dx;
    let rho = ooze_mesh::summation_densities(&pos, mass, KernelKind::CubicSpline, h);
    let vol: Vec<f32> = rho.iter().map(|&d| mass / d).collect();
    let input = FieldInput {
        positions: &pos,
        volumes: &vol,
        kernel: KernelKind::CubicSpline,
        h,
        cell,
    };
    let exact = if a.get(5).map(String::as_str) == Some("isotropic") {
        ooze_mesh::sample_field(&input).unwrap()
    } else {
        let k = ooze_mesh::anisotropic_kernels(&pos, h, dx, &AnisotropyParams::default());
        let mut rel: Vec<(f32, f32)> = k
            .ellipsoids
            .iter()
            .zip(&pos)
            .filter(|(_, q)| {
                q[0] > 0.1 && q[0] < 0.7 && q[1] > 0.1 && q[1] < 0.45 && q[2] > 0.1 && q[2] < 0.3
            })
            .map(|(e, _)| (e.det * h * h * h, e.extent[0] / (2.0 * h)))
            .collect();
        rel.sort_by(|a, b| a.0.total_cmp(&b.0));
        let n = rel.len();
        println!(
            "interior: {n} particles, det G h^3 deciles {:?}, x extent / 2h {:?}",
            (0..=10)
                .map(|i| rel[i * (n - 1) / 10].0)
                .collect::<Vec<_>>(),
            (0..=10)
                .map(|i| rel[i * (n - 1) / 10].1)
                .collect::<Vec<_>>()
        );
        let centred = FieldInput {
            positions: &k.centres,
            ..input
        };
        let margin: f32 = std::env::var("MARGIN").map_or(0.25, |m| m.parse().unwrap());
        let deep =
            ooze_mesh::sample_field_anisotropic(&centred, &k.ellipsoids, Some(t + margin)).unwrap();
        let exact = ooze_mesh::sample_field_anisotropic(&centred, &k.ellipsoids, None).unwrap();
        let same = ooze_mesh::marching_cubes(&exact, t) == ooze_mesh::marching_cubes(&deep, t);
        println!(
            "margin {margin}: {} of {} blocks deep, mesh identical to the exact field's: {same}",
            deep.blocks.iter().filter(|b| b.is_deep()).count(),
            deep.blocks.len()
        );
        exact
    };
    let iso = ooze_mesh::sample_field(&input).unwrap();
    // An interior block's points: grid indices 48..64 x 32..48 x 32..48.
    let (mut lo, mut at, mut lo_iso) = (f32::INFINITY, [0i64; 3], f32::INFINITY);
    let mut hist = [0usize; 12];
    for x in 48..64 {
        for y in 32..48 {
            for z in 32..48 {
                let v = exact.value([x, y, z]);
                hist[((v * 10.0) as usize).min(11)] += 1;
                if v < lo {
                    (lo, at) = (v, [x, y, z]);
                }
                lo_iso = lo_iso.min(iso.value([x, y, z]));
            }
        }
    }
    println!(
        "interior block: min {lo} at {at:?} (isotropic min {lo_iso}); histogram by 0.1: {hist:?}"
    );
    let mut mins: Vec<f32> = exact.blocks.iter().map(|b| b.min).collect();
    mins.sort_by(f32::total_cmp);
    let above = mins.iter().filter(|&&m| m > t + 0.25).count();
    println!("{} blocks, {} with min > {}", mins.len(), above, t + 0.25);
    let hist: Vec<f32> = (0..=10)
        .map(|i| mins[(i * (mins.len() - 1)) / 10])
        .collect();
    println!("block minima deciles {hist:?}");
}
