//! The distance transforms against their brute-force twin, analytic answers and their bounds.

use sprig::mask::Mask;
use sprig::sdf::reference::signed_field_reference;
use sprig::sdf::{Field, Method, dead_reckoning, empty_mask_value, exact, signed_field};
use sprig_runtime::format::sdf::encode_a8;
use sprig_runtime::sim::rng::SplitMix64;

/// A number in [0, bound) from the runtime's generator: the same masks on every machine.
fn below(random: &mut SplitMix64, bound: u64) -> u64 {
    random.next_u64() % bound
}

/// Random masks of many shapes: uniform noise of any density, blobs, and a few big pixels.
fn random_mask(random: &mut SplitMix64, width: usize, height: usize) -> Mask {
    match below(random, 3) {
        0 => {
            let fill = below(random, 101);
            Mask::from_fn(width, height, |_, _| below(random, 100) < fill)
        }
        1 => {
            let blobs: Vec<(f64, f64, f64)> = (0..1 + below(random, 4))
                .map(|_| {
                    let cx = below(random, width as u64 * 10) as f64 / 10.0;
                    let cy = below(random, height as u64 * 10) as f64 / 10.0;
                    (cx, cy, 0.5 + below(random, width.max(height) as u64 * 5) as f64 / 10.0)
                })
                .collect();
            Mask::from_fn(width, height, |x, y| {
                blobs.iter().any(|&(cx, cy, r)| (x as f64 + 0.5 - cx).powi(2) + (y as f64 + 0.5 - cy).powi(2) < r * r)
            })
        }
        _ => {
            let cell = 1 + below(random, 4) as usize;
            let cells: Vec<bool> = (0..width * height).map(|_| below(random, 2) == 0).collect();
            Mask::from_fn(width, height, |x, y| cells[(y / cell) * width + x / cell])
        }
    }
}

const ODD_SIZES: [(usize, usize); 14] = [
    (1, 1),
    (1, 2),
    (2, 1),
    (1, 17),
    (17, 1),
    (2, 2),
    (3, 5),
    (7, 13),
    (13, 7),
    (16, 16),
    (31, 9),
    (9, 31),
    (33, 33),
    (47, 20),
];

fn assert_close(got: &Field, want: &Field, tolerance: f32, what: &str) {
    assert_eq!((got.width, got.height), (want.width, want.height));
    for (index, (&a, &b)) in got.values.iter().zip(&want.values).enumerate() {
        assert!(
            (a - b).abs() <= tolerance,
            "{what}: pixel ({}, {}) of {}x{}: {a} vs reference {b}",
            index % got.width,
            index / got.width,
            got.width,
            got.height
        );
    }
}

#[test]
fn exact_equals_brute_force_on_hundreds_of_random_masks() {
    let mut random = SplitMix64::new(0x5eed_0001);
    let mut checked = 0;
    for &(width, height) in &ODD_SIZES {
        for _ in 0..30 {
            let mask = random_mask(&mut random, width, height);
            assert_close(&exact::signed_field(&mask), &signed_field_reference(&mask), 1e-4, "exact");
            checked += 1;
        }
    }
    assert!(checked >= 400);
}

#[test]
fn dead_reckoning_is_within_a_tenth_of_a_pixel_and_exact_in_the_band_on_random_masks() {
    let mut random = SplitMix64::new(0x5eed_0002);
    for &(width, height) in ODD_SIZES.iter().chain(&[(64, 64), (97, 41)]) {
        for _ in 0..25 {
            let mask = random_mask(&mut random, width, height);
            let reference = exact::signed_field(&mask);
            let approximate = dead_reckoning::signed_field(&mask);
            assert_close(&approximate, &reference, 0.1, "dead reckoning");
            for (&a, &b) in approximate.values.iter().zip(&reference.values) {
                if b.abs() <= 8.0 {
                    assert_eq!(encode_a8(a, 8.0), encode_a8(b, 8.0), "band code: {a} vs {b}");
                }
            }
        }
    }
}

#[test]
fn every_pixel_has_the_sign_of_its_class_and_is_at_least_half_a_pixel_from_the_edge() {
    let mut random = SplitMix64::new(0x5eed_0003);
    for method in [Method::DeadReckoning, Method::Exact] {
        for &(width, height) in &ODD_SIZES {
            let mask = random_mask(&mut random, width, height);
            if mask.inside_count() == 0 {
                continue;
            }
            let field = signed_field(&mask, method);
            for (&inside, &value) in mask.inside.iter().zip(&field.values) {
                assert_eq!(value > 0.0, inside, "{method:?}: {value}");
                assert!(value.abs() >= 0.5, "{method:?}: {value}");
            }
        }
    }
}

#[test]
fn a_filled_circle_matches_its_analytic_distance() {
    // Radius 40 off-centre by a fraction of a pixel; the binary mask limits accuracy to about a
    // pixel's diagonal half, and the convention puts the edge between pixel centres.
    let (size, radius, cx, cy) = (128usize, 40.0f64, 64.3f64, 63.8f64);
    let mask = Mask::from_fn(size, size, |x, y| (x as f64 + 0.5 - cx).hypot(y as f64 + 0.5 - cy) <= radius);
    for method in [Method::DeadReckoning, Method::Exact] {
        let field = signed_field(&mask, method);
        let mut total = 0.0;
        for y in 0..size {
            for x in 0..size {
                let analytic = radius - (x as f64 + 0.5 - cx).hypot(y as f64 + 0.5 - cy);
                let error = (f64::from(field.at(x, y)) - analytic).abs();
                assert!(error <= 0.75, "{method:?} ({x}, {y}): {} vs {analytic}", field.at(x, y));
                total += error;
            }
        }
        let mean = total / (size * size) as f64;
        assert!(mean <= 0.3, "{method:?}: mean error {mean}");
    }
}

#[test]
fn an_empty_mask_gives_the_documented_finite_value_and_a_full_mask_measures_to_the_frame() {
    for method in [Method::DeadReckoning, Method::Exact] {
        let empty = signed_field(&Mask::from_fn(5, 3, |_, _| false), method);
        assert!(empty.values.iter().all(|&value| value == empty_mask_value(5, 3)));
        let full = signed_field(&Mask::from_fn(7, 5, |_, _| true), method);
        assert_eq!(full.values, signed_field_reference(&Mask::from_fn(7, 5, |_, _| true)).values);
        assert_eq!(full.at(0, 0), 0.5);
        assert_eq!(full.at(3, 2), 2.5);
    }
}

#[test]
fn a_single_inside_pixel_gives_exact_euclidean_distances_around_it() {
    let mask = Mask::from_fn(21, 15, |x, y| (x, y) == (6, 9));
    for method in [Method::DeadReckoning, Method::Exact] {
        let field = signed_field(&mask, method);
        for y in 0..15 {
            for x in 0..21 {
                let expected = if (x, y) == (6, 9) {
                    0.5
                } else {
                    -(((x as f32 - 6.0).powi(2) + (y as f32 - 9.0).powi(2)).sqrt() - 0.5)
                };
                assert_eq!(field.at(x, y), expected, "{method:?} ({x}, {y})");
            }
        }
    }
}

#[test]
fn dead_reckoning_and_exact_agree_bit_for_bit_where_dead_reckoning_finds_the_nearest_pixel() {
    let mut random = SplitMix64::new(0x5eed_0004);
    let mask = random_mask(&mut random, 200, 150);
    let (approximate, reference) = (dead_reckoning::signed_field(&mask), exact::signed_field(&mask));
    let same = approximate.values.iter().zip(&reference.values).filter(|(a, b)| a == b).count();
    assert!(same as f64 >= 0.99 * reference.values.len() as f64, "{same} of {}", reference.values.len());
}

#[test]
fn the_exact_transform_gives_the_same_bits_on_any_thread_count() {
    let mut random = SplitMix64::new(0x5eed_0005);
    let mask = Mask::from_fn(700, 300, |_, _| below(&mut random, 1000) < 3);
    let one =
        rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("pool").install(|| exact::signed_field(&mask));
    let three =
        rayon::ThreadPoolBuilder::new().num_threads(3).build().expect("pool").install(|| exact::signed_field(&mask));
    assert_eq!(one, three);
}

/// The bits of a field, so that equal means identical.
fn bits(field: &Field) -> Vec<u32> {
    field.values.iter().map(|value| value.to_bits()).collect()
}

#[test]
fn the_exact_transform_gives_the_brute_force_bits_in_any_band_count_and_on_any_thread_count() {
    let pools: Vec<_> =
        [1, 2, 3].map(|threads| rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("pool")).into();
    let mut random = SplitMix64::new(0x5eed_0016);
    let sizes = ODD_SIZES.iter().copied().chain([(61, 45), (3, 97), (97, 3), (101, 67)]);
    let mut checked = 0;
    for (width, height) in sizes {
        for round in 0..12 {
            // Every fourth mask is a few scattered pixels: most columns then have no pixel of the
            // other class, the far-column case.
            let mask = if round % 4 == 3 {
                Mask::from_fn(width, height, |_, _| below(&mut random, 1000) < 8)
            } else {
                random_mask(&mut random, width, height)
            };
            let want = bits(&signed_field_reference(&mask));
            for bands in [1, 2, 3, 5, height] {
                assert_eq!(
                    bits(&exact::signed_field_in_bands(&mask, bands)),
                    want,
                    "{width}x{height} in {bands} bands"
                );
            }
            for pool in &pools {
                let threads = pool.current_num_threads();
                assert_eq!(bits(&pool.install(|| exact::signed_field(&mask))), want, "{width}x{height} on {threads}");
            }
            checked += 1;
        }
    }
    assert_eq!(checked, 18 * 12);
}

#[test]
fn the_exact_transform_gives_the_brute_force_bits_on_baseline_and_avx2_instructions() {
    use sprig::sdf::lanes::Vectors;
    let mut vectors = vec![Vectors::Baseline];
    if Vectors::avx2_available() {
        vectors.push(Vectors::Avx2);
    } else {
        eprintln!("this CPU has no AVX2: only the baseline build runs here");
    }
    let mut random = SplitMix64::new(0x5eed_0017);
    // Every width from 1 to 41 (most not a multiple of a vector's lanes), then odd sizes; every
    // third mask is a few scattered pixels, so most columns hold no pixel of the other class.
    let mut sizes: Vec<(usize, usize)> = (1..=41).map(|width| (width, 1 + width % 13 * 3)).collect();
    sizes.extend(ODD_SIZES.iter().chain(&[(64, 64), (97, 41), (129, 7)]));
    let mut checked = 0;
    for (index, &(width, height)) in sizes.iter().enumerate() {
        for round in 0..3 {
            let mask = if (index + round) % 3 == 2 {
                Mask::from_fn(width, height, |_, _| below(&mut random, 1000) < 6)
            } else {
                random_mask(&mut random, width, height)
            };
            let want = bits(&signed_field_reference(&mask));
            for &vectors in &vectors {
                for bands in [1, 2, 3] {
                    assert!(
                        bits(&exact::signed_field_with(&mask, bands, vectors)) == want,
                        "{width}x{height} in {bands} bands on {vectors:?}"
                    );
                }
            }
            checked += 1;
        }
    }
    assert_eq!(checked, (41 + ODD_SIZES.len() + 3) * 3);
}

/// Wide masks whose columns mostly hold no pixel of the other class (never-lowest parabolas that
/// are left out), one pixel in a corner or on an edge: the banded, vectorised transform against
/// one band of the baseline build, whose bits the brute-force tests pin on small masks.
#[test]
fn the_exact_transform_on_wide_sparse_masks_gives_the_bits_of_one_baseline_band() {
    use sprig::sdf::lanes::Vectors;
    let masks = [
        Mask::from_fn(517, 263, |x, y| (x, y) == (516, 262)),
        Mask::from_fn(517, 263, |x, y| (x, y) == (0, 131)),
        Mask::from_fn(333, 200, |x, y| x == 100 && y > 150),
        Mask::from_fn(600, 90, |x, y| (x as f64 - 300.0).hypot(y as f64 - 45.0) < 30.0),
    ];
    for mask in &masks {
        let want = bits(&exact::signed_field_with(mask, 1, Vectors::Baseline));
        for bands in [2, 3, 7] {
            assert!(
                bits(&exact::signed_field_in_bands(mask, bands)) == want,
                "{}x{} in {bands}",
                mask.width,
                mask.height
            );
        }
    }
    // A spot check of the far case against the definition: the pixel farthest from the lone one.
    let field = exact::signed_field_in_bands(&masks[0], 3);
    assert_eq!(field.at(0, 0), -((516.0f32 * 516.0 + 262.0 * 262.0).sqrt() - 0.5));
}

#[test]
fn dead_reckoning_in_bands_gives_the_bits_of_one_band() {
    let mut random = SplitMix64::new(0x5eed_0006);
    let mut masks: Vec<Mask> = Vec::new();
    for &(width, height) in ODD_SIZES.iter().chain(&[(64, 64), (97, 41), (23, 150), (150, 23)]) {
        masks.extend((0..6).map(|_| random_mask(&mut random, width, height)));
    }
    // Targets that the stitching must carry across whole bands: one inside pixel at the top, one
    // at the bottom, and a thin slanted line.
    masks.push(Mask::from_fn(40, 90, |x, y| (x, y) == (3, 0)));
    masks.push(Mask::from_fn(40, 90, |x, y| (x, y) == (36, 89)));
    masks.push(Mask::from_fn(90, 90, |x, y| (x as i64 * 2 - y as i64 - 20).abs() <= 1));
    for mask in &masks {
        let one = bits(&dead_reckoning::signed_field_in_bands(mask, 1));
        for bands in 2..=7 {
            let banded = bits(&dead_reckoning::signed_field_in_bands(mask, bands));
            assert!(banded == one, "{}x{} mask in {bands} bands differs from one band", mask.width, mask.height);
        }
    }
}

/// Bands taller than the rows a backward band keeps for its stitch (64), with targets that reach
/// across whole bands. At 2 bands the first mask's forward stitch ends within 11 rows (every pixel
/// from row 310 on is a seed), but its backward stitch runs about 150 rows, so the band's forward
/// rows must be recomputed before it is redone; the others run one band's backward pass instead.
#[test]
fn dead_reckoning_bands_past_the_kept_rows_give_the_bits_of_one_band() {
    let mut random = SplitMix64::new(0x5eed_0009);
    let mut masks = vec![
        Mask::from_fn(37, 600, |x, y| (x, y) == (5, 0) || (y >= 310 && (x + y) % 2 == 0)),
        Mask::from_fn(37, 600, |x, y| (x, y) == (30, 599)),
        Mask::from_fn(37, 600, |x, y| (x, y) == (2, 0)),
        Mask::from_fn(41, 600, |x, y| (x, y) == (20, 300) || (x, y) == (0, 599)),
        Mask::from_fn(300, 400, |x, y| (x as i64 * 5 - y as i64 * 11 - 100).abs() <= 6),
        Mask::from_fn(9, 700, |x, y| x == 8 && y > 650),
    ];
    masks.extend([(1, 500), (7, 450), (33, 333)].map(|(width, height)| random_mask(&mut random, width, height)));
    for mask in &masks {
        let one = bits(&dead_reckoning::signed_field_in_bands(mask, 1));
        for bands in 2..=5 {
            let banded = bits(&dead_reckoning::signed_field_in_bands(mask, bands));
            assert!(banded == one, "{}x{} mask in {bands} bands differs from one band", mask.width, mask.height);
        }
    }
}

#[test]
fn both_transforms_give_the_same_bits_on_one_and_several_threads() {
    let mut random = SplitMix64::new(0x5eed_0007);
    // Tall enough for dead reckoning to cut it into one band per thread; odd widths (1, a few
    // pixels, not a multiple of the 8-lane step) too.
    let mut masks = vec![
        random_mask(&mut random, 301, 700),
        Mask::from_fn(257, 600, |x, y| (x, y) == (200, 3)),
        Mask::from_fn(200, 520, |x, y| (x as f64 - 90.3).hypot(y as f64 - 260.2) < 70.0),
    ];
    masks.extend([1, 3, 9, 17, 63, 129].map(|width| random_mask(&mut random, width, 400)));
    for mask in &masks {
        for method in [Method::DeadReckoning, Method::Exact] {
            let on = |threads: usize| {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("pool");
                bits(&pool.install(|| signed_field(mask, method)))
            };
            let one = on(1);
            for threads in [2, 3, 4] {
                assert!(on(threads) == one, "{method:?} on {threads} threads differs from one thread");
            }
        }
    }
}

#[test]
fn dead_reckoning_on_avx2_gives_the_bits_of_the_baseline_build() {
    use dead_reckoning::Vectors;
    if !Vectors::avx2_available() {
        eprintln!("this CPU has no AVX2: only the baseline kernel runs here");
        return;
    }
    let mut random = SplitMix64::new(0x5eed_0008);
    // Every width from 1 to 41 (most not a multiple of the 8-lane step), and a few wide rows.
    let mut masks: Vec<Mask> = (1..=41).map(|width| random_mask(&mut random, width, 1 + width % 13 * 3)).collect();
    for &(width, height) in ODD_SIZES.iter().chain(&[(64, 64), (97, 41), (1001, 9), (517, 263)]) {
        masks.extend((0..4).map(|_| random_mask(&mut random, width, height)));
    }
    masks.push(Mask::from_fn(203, 130, |x, y| (x, y) == (202, 129)));
    for mask in &masks {
        for bands in [1, 3] {
            let baseline = bits(&dead_reckoning::signed_field_with(mask, bands, Vectors::Baseline));
            let avx2 = bits(&dead_reckoning::signed_field_with(mask, bands, Vectors::Avx2));
            assert!(
                avx2 == baseline,
                "{}x{} mask in {bands} bands: AVX2 differs from baseline",
                mask.width,
                mask.height
            );
        }
    }
}
