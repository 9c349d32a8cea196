//! Runs the integration example (`crates/ntc-wgpu/examples/lit_quad.rs`) end to end.

#[allow(dead_code, unreachable_pub)]
#[path = "../../crates/ntc-wgpu/examples/lit_quad.rs"]
mod lit_quad;

use libtest_mimic::Failed;

use crate::materials;

pub const TESTS: &[(&str, crate::Test)] = &[(
    "example_renders_a_lit_quad_and_accumulation_converges",
    example,
)];

/// Mean absolute difference of two images' RGB, in 8-bit steps.
fn distance(a: &image::RgbaImage, b: &image::RgbaImage) -> f64 {
    let sum: u64 = a
        .pixels()
        .zip(b.pixels())
        .map(|(p, q)| (0..3).map(|i| u64::from(p[i].abs_diff(q[i]))).sum::<u64>())
        .sum();
    sum as f64 / f64::from(3 * a.width() * a.height())
}

fn example() -> Result<(), Failed> {
    let dir = std::env::temp_dir().join(format!("ntc-example-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let path = dir.join("pbr.ntc");
    materials::label_pbr(materials::trained(48, 48, 7, "0.5", 80)).write_to_path(&path)?;
    let render = |frames: u32, name: &str| {
        lit_quad::run(&lit_quad::Options {
            material: path.clone(),
            output: dir.join(name),
            width: 96,
            height: 64,
            frames,
        })
    };
    let one = render(1, "one.png")?;
    let few = render(8, "few.png")?;
    let many = render(48, "many.png")?;
    // The PNG on disk is the image rendered.
    let back = image::open(dir.join("few.png"))?.to_rgba8();
    assert_eq!(back, few.image);
    // The quad covers the middle of the image and is lit: not the background colour.
    let bg = *one.image.get_pixel(0, 0);
    let centre = *few.image.get_pixel(48, 40);
    assert_ne!(centre, bg, "the quad is not drawn");
    let lit = few.image.pixels().filter(|p| **p != bg).count();
    assert!(
        lit > 96 * 64 / 4,
        "only {lit} pixels differ from the background"
    );
    // Temporal accumulation resolves the stochastic noise: more frames, closer to converged.
    let (d1, d8) = (
        distance(&one.image, &many.image),
        distance(&few.image, &many.image),
    );
    eprintln!(
        "lit_quad on {}: mean |1 frame - 48 frames| {d1:.2}, |8 frames - 48 frames| {d8:.2} (8-bit steps)",
        few.adapter
    );
    assert!(
        d8 < 0.6 * d1,
        "accumulation does not converge: {d1} vs {d8}"
    );
    // A missing material is a clear error, not a panic.
    let err = lit_quad::run(&lit_quad::Options {
        material: dir.join("missing.ntc"),
        output: dir.join("x.png"),
        width: 8,
        height: 8,
        frames: 1,
    })
    .unwrap_err();
    assert!(err.to_string().contains("missing.ntc"), "{err}");
    assert!(!dir.join("x.png").exists());
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}
