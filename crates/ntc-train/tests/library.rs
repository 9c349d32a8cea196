//! The library's pipeline on the repository's real material (`tests/data/PavingStones113_256`,
//! downsampled further so the test is quick): what an asset pipeline that links `ntc-train`
//! gets, and the checks it relies on.

use std::path::PathBuf;

use ntc_train::eval::Codec;
use ntc_train::pipeline::profile::Profile;
use ntc_train::{Event, Options};

fn set() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/PavingStones113_256")
}

fn quick() -> Options {
    let mut o = Options {
        profile: Profile::P0_5,
        ..Options::default()
    };
    o.load.max_size = Some(32);
    o.load.normal_y_down = true;
    o.train.steps = Some(40);
    o.train.batch = 512;
    o.train.threads = 2;
    o.train.seed = 5;
    o
}

#[test]
fn compress_loads_trains_packs_and_measures_the_in_repo_material() {
    let mut loaded = None;
    let mut last_step = 0;
    let mut shape = None;
    let c = ntc_train::compress(&set(), &quick(), |e| match e {
        Event::Loaded { maps, data, .. } => loaded = Some((maps, data.width, data.channel_count())),
        Event::Shape(chosen) => shape = Some(chosen.clone()),
        Event::Training(p) => last_step = p.step,
        _ => {}
    })
    .unwrap();
    // 32^2 is too small for profile 0.5's rate (the network alone weighs more): the
    // profile's own shape, said so.
    let shape = shape.expect("the shape was reported");
    assert_eq!(shape.shape, Profile::P0_5.shape());
    assert!(shape.note.unwrap().contains("too small"));
    assert_eq!(
        loaded,
        Some((4, 32, 8)),
        "colour, normal, roughness, AO at 32^2"
    );
    assert_eq!((c.training.steps, last_step), (40, 40));
    assert_eq!(c.bytes, c.material.to_bytes().unwrap().len() as u64);
    assert!(
        c.quality.psnr > 15.0 && c.quality.psnr < 60.0,
        "{}",
        c.quality.psnr
    );
    // The metadata names what made it, and its PSNR is the measured one.
    let meta = |k: &str| {
        c.material
            .metadata
            .iter()
            .find(|(key, _)| key == k)
            .map(|(_, v)| v.clone())
    };
    assert_eq!(meta("profile").as_deref(), Some("0.5"));
    assert_eq!(meta("steps").as_deref(), Some("40"));
    assert_eq!(meta("psnr"), Some(format!("{:.3}", c.quality.psnr)));
    // The same seed, threads and kernel give the same file.
    let again = ntc_train::compress(&set(), &quick(), |_| {}).unwrap();
    assert_eq!(
        again.material.to_bytes().unwrap(),
        c.material.to_bytes().unwrap()
    );
    // The measurement record: the same figures, and bppc by the one definition.
    let options = quick().load;
    let data = ntc_train::io::load::load(
        &ntc_train::io::load::discover(&set(), &options).unwrap(),
        &options,
    )
    .unwrap();
    let m = c.measurement("paving", &data);
    assert_eq!(
        m.codec,
        Codec::Ntc {
            profile: "0.5".into()
        }
    );
    assert_eq!(m.psnr, c.quality.psnr);
    assert_eq!(m.bppc, c.material.bppc().unwrap());
    assert_eq!(m.psnr_per_channel.len(), 8);
    assert_eq!(m.psnr_per_channel[0].0, "color.r");
    let json: serde_json::Value = serde_json::from_str(&m.to_json()).unwrap();
    assert_eq!(json["codec"]["kind"], "ntc");
    assert_eq!(json["steps"], 40);
    assert!(json["psnr_per_channel"]["roughness"].is_number());
    assert_eq!(json["psnr_per_mip"][0]["width"], 32);
}

#[test]
fn the_pipeline_refuses_bad_settings_and_overwriting_its_inputs() {
    let mut o = quick();
    o.train.steps = Some(0);
    let e = ntc_train::compress(&set(), &o, |_| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("--steps"), "{e}");
    let mut o = quick();
    o.train.lr_network = f32::NAN;
    let e = ntc_train::compress(&set(), &o, |_| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("--lr-network"), "{e}");
    let mut o = quick();
    o.overrides.hidden = Some(vec![]);
    assert!(ntc_train::compress(&set(), &o, |_| {}).is_err());
    // An output that is one of the input maps is refused before anything is loaded.
    let color = set().join("PavingStones113_color.png");
    let before = std::fs::read(&color).unwrap();
    let mut loaded = false;
    let e = ntc_train::compress_to_path(&set(), &color, &quick(), |_| loaded = true)
        .unwrap_err()
        .to_string();
    assert!(e.contains("one of the input maps"), "{e}");
    assert!(!loaded);
    assert_eq!(std::fs::read(&color).unwrap(), before);
}

/// A set of `w x h` and `c` channels with its full mip count, for sizing shapes only (every
/// mip is a stand-in: `Options::shape_bppc` reads the sizes, channels and mip count).
fn shape_only_set(w: u32, h: u32, c: usize) -> ntc_train::io::load::TextureSetData {
    let mut data = ntc_train::io::load::synthetic_set(4, 4, c);
    data.width = w;
    data.height = h;
    data.mips = vec![data.mips[0].clone(); ntc_format::full_mip_count(w, h) as usize];
    data
}

/// `--bppc X` lands within 2% of X wherever the channel counts' steps allow it: rates from
/// 0.2 to 3 BPPC on sets of 1 to 16 channels from 1024x512 to 4096^2 whenever the rate
/// times the channel count is at least 1.4 (every real set: 8 to 10 channels; the file's
/// whole size, network and headers included). Below that, with the grids at the paper's
/// sizes, one latent channel is more than 2% of the rate, and the rate is refused, naming
/// the nearest that land (measured: 6 channels at 0.2, 4 at 0.3, 2 at 0.5, 1 at 1.0). The
/// named profiles land within 5% of their names on 1024^2 and larger sets of 3 to 16
/// channels.
#[test]
fn fitted_shapes_land_on_the_rate_for_any_channel_count() {
    for (w, h) in [(1024, 1024), (2048, 2048), (1024, 512), (4096, 4096)] {
        for c in [1, 2, 3, 4, 6, 8, 9, 10, 12, 16] {
            let data = shape_only_set(w, h, c);
            for x in [0.2, 0.3, 0.5, 0.75, 1.0, 1.4, 2.25, 3.0] {
                let o = Options {
                    bppc: Some(x),
                    ..Options::default()
                };
                match o.choose_shape(&data) {
                    Ok(chosen) => {
                        assert!(
                            (chosen.bppc / x - 1.0).abs() <= ntc_train::pipeline::RATE_TOLERANCE,
                            "{w}x{h}, {c} channels, {x} BPPC: {:.4}",
                            chosen.bppc
                        );
                        assert_eq!(chosen.bppc, o.shape_bppc(&chosen.shape, &data));
                        assert!(chosen.shape.check().is_ok());
                    }
                    Err(e) => {
                        assert!(c as f64 * x < 1.4, "{w}x{h}, {c} channels, {x} BPPC: {e}");
                        let e = e.to_string();
                        assert!(e.contains("nearest") || e.contains("run from"), "{e}");
                    }
                }
            }
            if w == h && c >= 3 {
                for p in Profile::ALL {
                    let o = Options {
                        profile: p,
                        ..Options::default()
                    };
                    let chosen = o.choose_shape(&data).unwrap();
                    assert_eq!(chosen.target, Some(p.bppc()), "{w}, {c}, {p}");
                    let off = (chosen.bppc / p.bppc() - 1.0).abs();
                    assert!(
                        off <= 0.05,
                        "{w}^2, {c} channels, profile {p}: {:.4}",
                        chosen.bppc
                    );
                }
            }
        }
    }
}

/// Near profile 1.0's rate the fit puts most of the latent channels in G0 on sets up to
/// 1024^2 texels (its `channel_ratio`, 0.36 G1 per G0 channel, measured better than the
/// table's 10/12) and most in G1 on larger ones (4.5, and 2.7 at 2.25's rate: measured
/// better on 2048^2 sets), and the other designs keep their table's ratio.
#[test]
fn profile_1_s_fit_follows_the_set_size_and_the_others_keep_the_table_s_ratio() {
    for (size, c) in [(1024, 8), (1024, 9), (1024, 10), (2048, 8), (2048, 9)] {
        let data = shape_only_set(size, size, c);
        let texels = u64::from(size) * u64::from(size);
        for (x, profile) in [
            (1.0, Profile::P1_0),
            (1.15, Profile::P1_0),
            (2.25, Profile::P2_25),
        ] {
            let o = Options {
                bppc: Some(x),
                ..Options::default()
            };
            let s = o.choose_shape(&data).unwrap().shape;
            let ratio = f64::from(s.c1) / f64::from(s.c0);
            let wanted = profile.channel_ratio(texels);
            let table = f64::from(profile.shape().c1) / f64::from(profile.shape().c0);
            let at = format!(
                "{size}^2, {c} channels at {x}: {}/{} (aim {wanted:.2})",
                s.c0, s.c1
            );
            assert!((ratio / wanted).ln().abs() < 0.4, "{at}");
            let large = texels > ntc_train::pipeline::profile::LARGE_SET_TEXELS;
            if large {
                // More G1 than the table at both rates.
                assert!(ratio > table * 1.4, "{at}");
            } else if profile == Profile::P1_0 {
                assert!(ratio < table * 0.7, "{at}");
            } else {
                assert_eq!(wanted, table);
            }
        }
    }
}

/// A long run (600 s or more per 1024^2 texels) near profile 1.0's rate trains three
/// hidden layers, still within the rate; shorter runs, step runs, other designs and small
/// sets keep two, and `--hidden` overrides either.
#[test]
fn long_runs_near_profile_1_0_train_a_third_hidden_layer() {
    use std::time::Duration;
    let hidden = |(w, h): (u32, u32), bppc: f64, budget: Option<u64>, steps: Option<u32>| {
        let data = shape_only_set(w, h, 8);
        let mut o = Options {
            bppc: Some(bppc),
            ..Options::default()
        };
        o.train.time_budget = budget.map(Duration::from_secs);
        o.train.steps = steps;
        let chosen = o.choose_shape(&data).unwrap();
        assert!(
            (chosen.bppc / bppc - 1.0).abs() <= ntc_train::pipeline::RATE_TOLERANCE,
            "{w}x{h} at {bppc}: {:.4}",
            chosen.bppc
        );
        assert_eq!(chosen.shape.hidden, o.hidden(&data));
        chosen.shape.hidden.len()
    };
    assert_eq!(hidden((1024, 1024), 1.111, Some(600), None), 3);
    assert_eq!(hidden((1024, 1024), 1.111, Some(600), Some(1_000_000)), 3);
    assert_eq!(hidden((1024, 512), 1.185, Some(300), None), 3);
    assert_eq!(hidden((1024, 1024), 0.9, Some(900), None), 3);
    // Shorter (the default budget is 300 s for 1024^2), a step run, 0.5's or 2.25's
    // design, a set under 512^2 texels, a 2048^2 set at 1200 s (300 s per 1024^2).
    assert_eq!(hidden((1024, 1024), 1.111, Some(599), None), 2);
    assert_eq!(hidden((1024, 1024), 1.111, None, None), 2);
    assert_eq!(hidden((1024, 1024), 1.111, None, Some(100_000)), 2);
    assert_eq!(hidden((1024, 1024), 0.5, Some(600), None), 2);
    assert_eq!(hidden((1024, 1024), 2.25, Some(600), None), 2);
    assert_eq!(hidden((256, 256), 1.111, Some(600), None), 2);
    assert_eq!(hidden((2048, 2048), 1.111, Some(1200), None), 2);
    let data = shape_only_set(1024, 1024, 8);
    let mut o = Options::default();
    o.train.time_budget = Some(Duration::from_secs(600));
    o.overrides.hidden = Some(vec![32, 48]);
    assert_eq!(o.choose_shape(&data).unwrap().shape.hidden, vec![32, 48]);
}

/// The rate of a chosen shape is the rate of the file training it writes, and more bits
/// asked for give more bits: rates between the profiles, int8 weights, a small set.
#[test]
fn the_chosen_rate_is_the_written_file_s_rate() {
    let data = ntc_train::io::load::synthetic_set(192, 160, 4);
    for (x, int8) in [(1.2, false), (2.0, false), (3.5, false), (2.0, true)] {
        let mut o = Options {
            bppc: Some(x),
            ..Options::default()
        };
        o.train.steps = Some(2);
        o.train.batch = 256;
        o.train.threads = 1;
        o.train.int8 = int8;
        let chosen = o.choose_shape(&data).unwrap();
        let c = ntc_train::compress_set(&data, &o, |_| {}).unwrap();
        let file = ntc_format::bppc(c.bytes, data.width, data.height, data.channel_count());
        // The metadata's values (steps, PSNR) are sized before training: a few bytes.
        let bytes_off = (file - chosen.bppc).abs() * f64::from(192 * 160 * 4) / 8.0;
        assert!(
            bytes_off <= 8.0,
            "{x}: file {file:.5}, chosen {:.5}",
            chosen.bppc
        );
        assert!(
            (file / x - 1.0).abs() <= ntc_train::pipeline::RATE_TOLERANCE,
            "{x}: {file:.4}"
        );
        assert_eq!(
            c.material
                .metadata
                .iter()
                .find(|(k, _)| k == "profile")
                .unwrap()
                .1,
            format!("bppc {x}")
        );
    }
}

/// A rate no shape reaches for the set is refused, naming what it can reach; a named
/// profile on a set too small for its rate keeps the profile's own shape and says so; and
/// `--bppc` does not mix with the manual grid options.
#[test]
fn rates_out_of_reach_are_refused_and_small_sets_keep_the_profile_shape() {
    let data = ntc_train::io::load::synthetic_set(64, 64, 3);
    let o = Options {
        bppc: Some(0.5),
        ..Options::default()
    };
    let e = o.choose_shape(&data).unwrap_err().to_string();
    assert!(e.contains("0.5 BPPC") && e.contains("run from"), "{e}");
    let o = Options::default();
    let chosen = o.choose_shape(&data).unwrap();
    assert_eq!(chosen.shape, Profile::P1_0.shape());
    assert!(chosen.target.is_none() && chosen.note.unwrap().contains("too small"));
    let mut o = Options {
        bppc: Some(2.0),
        ..Options::default()
    };
    o.overrides.c0 = Some(4);
    let e = o.check().unwrap_err().to_string();
    assert!(e.contains("--bppc") && e.contains("--c0"), "{e}");
    for bad in [0.0, -1.0, f64::NAN] {
        let o = Options {
            bppc: Some(bad),
            ..Options::default()
        };
        assert!(o.check().unwrap_err().to_string().contains("--bppc"));
    }
}

/// Rate control: a first run, then moves that take channels out of the trained model (or a
/// fresh run at a higher rate when the first is short), each reported; the file is the
/// smallest that reached the target (else the best), marked chosen; the trials' lengths
/// add up to at most two runs; an unknown channel is refused by name.
#[test]
fn a_quality_target_searches_the_rate_in_trials() {
    use ntc_train::QualityTarget;
    use ntc_train::pipeline::search::FIRST;
    let data = ntc_train::io::load::synthetic_set(192, 160, 4);
    let run = |target: QualityTarget| {
        let mut o = Options {
            bppc: Some(2.0),
            target: Some(target),
            ..Options::default()
        };
        // A step run: the first trial is 80% of 64 steps, each move 20%.
        o.train.steps = Some(64);
        o.train.batch = 256;
        o.train.threads = 1;
        let mut reported = Vec::new();
        let c = ntc_train::compress_set(&data, &o, |e| {
            if let Event::Trial(t) = e {
                reported.push(t.clone());
            }
        })
        .unwrap();
        (c, reported)
    };
    for (db, smaller) in [(10.0, true), (80.0, false)] {
        let (c, reported) = run(QualityTarget {
            psnr: Some(db),
            channels: Vec::new(),
        });
        // As reported while it ran (which file is chosen is known only at the end).
        let unmarked: Vec<_> = c
            .trials
            .iter()
            .map(|t| ntc_train::Trial {
                chosen: false,
                ..t.clone()
            })
            .collect();
        assert_eq!(unmarked, reported);
        assert!(c.trials.len() >= 2, "{db} dB: {:?}", c.trials);
        let first = &c.trials[0];
        assert!(first.length == FIRST && !first.continued);
        let spent: f64 = c.trials.iter().map(|t| t.length).sum();
        assert!(spent <= 2.0 + 1e-9, "{db} dB: {spent} runs");
        let kept: Vec<_> = c.trials.iter().filter(|t| t.chosen).collect();
        assert_eq!(kept.len(), 1, "{db} dB: {:?}", c.trials);
        let kept = kept[0];
        assert_eq!(kept.psnr, c.quality.psnr);
        assert!((kept.margin - (c.quality.psnr - db)).abs() < 1e-12);
        let file = ntc_format::bppc(c.bytes, data.width, data.height, data.channel_count());
        assert_eq!(kept.bppc, file);
        // The file itself: its latent channels are the chosen trial's.
        let l0 = &c.material.latents.levels[0];
        assert_eq!((l0.g0.channels, l0.g1.channels), kept.channels);
        if smaller {
            // Far over the target: moves take channels out, each to a smaller file, and
            // the smallest (all reach 10 dB) is the result.
            assert!(c.trials[1..].iter().all(|t| t.continued), "{:?}", c.trials);
            for w in c.trials.windows(2) {
                assert!(w[1].bppc < w[0].bppc, "{:?}", c.trials);
            }
            assert!(c.trials.iter().all(|t| t.margin >= 0.0));
            assert!(kept.bppc < first.bppc && kept == c.trials.last().unwrap());
            // Every trial with the steps it was given: 52 then 13 each.
            assert!(c.training.steps <= 13, "{}", c.training.steps);
        } else {
            // Out of reach: a fresh run at a higher rate, trained on for the time left;
            // the best file is the result.
            assert_eq!(c.trials.len(), 3, "{:?}", c.trials);
            assert!(!c.trials[1].continued && c.trials[1].bppc > first.bppc);
            assert!(c.trials[2].continued && c.trials[2].channels == c.trials[1].channels);
            assert!((spent - 2.0).abs() < 1e-9, "{spent}");
            assert!(c.trials.iter().all(|t| t.margin < 0.0));
            let best = c.trials.iter().map(|t| t.margin).fold(f64::MIN, f64::max);
            assert_eq!(kept.margin, best);
        }
    }
    // A channel target counts: the margin is the worst of the pooled and the channel's.
    let (c, _) = run(QualityTarget {
        psnr: Some(10.0),
        channels: vec![("c1".to_string(), 75.0)],
    });
    let kept = c.trials.iter().find(|t| t.chosen).unwrap();
    assert!((kept.margin - (c.quality.psnr_per_channel[1] - 75.0)).abs() < 1e-12);
    let mut o = Options {
        target: Some(QualityTarget {
            psnr: None,
            channels: vec![("normal".to_string(), 30.0)],
        }),
        ..Options::default()
    };
    o.train.steps = Some(8);
    let e = ntc_train::compress_set(&data, &o, |_| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("\"normal\"") && e.contains("c0, c1"), "{e}");
}

/// Where no channel can go (one per grid), the moves resample level 0's grids instead: each
/// trial a smaller file than the last, the channels unchanged, and the file the chosen
/// trial's, with its level 0 grids smaller than the layout a fresh model gets.
#[test]
fn with_no_channel_to_take_out_a_move_resizes_a_grid() {
    use ntc_train::QualityTarget;
    let data = ntc_train::io::load::synthetic_set(192, 160, 4);
    let mut o = Options {
        target: Some(QualityTarget {
            psnr: Some(10.0),
            channels: Vec::new(),
        }),
        ..Options::default()
    };
    // The lowest rate a fitted shape has: one channel per grid.
    let (lowest, _) = o.rates(&data).range(&o.hidden(&data));
    o.bppc = Some(lowest);
    o.train.steps = Some(64);
    o.train.batch = 256;
    o.train.threads = 1;
    let c = ntc_train::compress_set(&data, &o, |_| {}).unwrap();
    let first = &c.trials[0];
    assert_eq!(first.channels, (1, 1));
    assert!(c.trials.len() >= 2, "{:?}", c.trials);
    for w in c.trials.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        assert!(b.continued && b.channels == (1, 1), "{:?}", c.trials);
        assert!(b.bppc < a.bppc, "{:?}", c.trials);
        // One grid at a time, each axis no larger, the cells at least halved no further.
        let smaller = |i: usize| b.level0[i].0 <= a.level0[i].0 && b.level0[i].1 <= a.level0[i].1;
        assert!(
            smaller(0) && smaller(1) && b.level0 != a.level0,
            "{:?}",
            c.trials
        );
        for i in 0..2 {
            let cells = |t: &ntc_train::Trial| f64::from(t.level0[i].0 * t.level0[i].1);
            assert!(cells(b) >= 0.5 * cells(a) - 1e-9, "{:?}", c.trials);
        }
    }
    let kept = c.trials.iter().find(|t| t.chosen).unwrap();
    assert!(kept == c.trials.last().unwrap() && kept.margin >= 0.0);
    let l0 = &c.material.latents.levels[0];
    assert_eq!(
        [(l0.g0.width, l0.g0.height), (l0.g1.width, l0.g1.height)],
        kept.level0
    );
    assert_ne!(kept.level0, first.level0);
    assert_eq!(
        kept.bppc,
        ntc_format::bppc(c.bytes, data.width, data.height, data.channel_count())
    );
    // A file a reader accepts, as written.
    let bytes = c.material.to_bytes().unwrap();
    assert_eq!(bytes.len() as u64, c.bytes);
    ntc_format::Material::from_bytes(&bytes, &ntc_format::Limits::default()).unwrap();
}

/// A 48x48 material folder of a colour map, a normal map whose vectors are unit length (or,
/// `unit = false`, 0.8 of that) and a roughness map; `normal = false` leaves the normal map
/// out.
fn normal_set(name: &str, unit: bool, normal: bool) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ntc-library-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let n = 48u32;
    let color = image::RgbImage::from_fn(n, n, |x, y| {
        image::Rgb([(x * 5) as u8, (y * 5) as u8, ((x + y) * 2) as u8])
    });
    color.save(dir.join("Set_color.png")).unwrap();
    let rough = image::GrayImage::from_fn(n, n, |x, y| image::Luma([((x * y) % 251) as u8]));
    rough.save(dir.join("Set_roughness.png")).unwrap();
    if normal {
        let length = if unit { 1.0 } else { 0.8 };
        let map = image::ImageBuffer::<image::Rgb<u16>, _>::from_fn(n, n, |x, y| {
            let (a, b) = (x as f32 * 0.2, y as f32 * 0.15);
            let v = [0.4 * a.sin(), 0.4 * b.cos(), 1.0];
            let len = (v[0] * v[0] + v[1] * v[1] + 1.0).sqrt() / length;
            image::Rgb(v.map(|c| ((c / len * 0.5 + 0.5) * 65535.0).round() as u16))
        });
        map.save(dir.join("Set_normal.png")).unwrap();
    }
    dir
}

#[test]
fn a_derived_normal_z_comes_last_is_not_trained_and_is_still_scored() {
    use ntc_train::io::load::{self, LoadOptions, NormalZ};
    let loaded = |dir: &PathBuf, normal_z| {
        let options = LoadOptions {
            normal_z,
            ..LoadOptions::default()
        };
        load::load(&load::discover(dir, &options).unwrap(), &options)
    };
    let unit = normal_set("unit", true, true);
    let short = normal_set("short", false, true);
    let none = normal_set("none", true, false);
    let names = |d: &load::TextureSetData| -> Vec<String> {
        d.channels.iter().map(|c| c.name.clone()).collect()
    };

    // Stored (the default): the maps' order, nothing derived.
    let stored = loaded(&unit, NormalZ::default()).unwrap();
    assert_eq!(
        names(&stored),
        [
            "color.r",
            "color.g",
            "color.b",
            "normal.x",
            "normal.y",
            "normal.z",
            "roughness"
        ]
    );
    assert!(stored.channels.iter().all(|c| c.derived.is_none()));
    // Derived: z moves last, naming its inputs, and its values move with it.
    let data = loaded(&unit, NormalZ::Derived).unwrap();
    assert_eq!(
        names(&data),
        [
            "color.r",
            "color.g",
            "color.b",
            "normal.x",
            "normal.y",
            "roughness",
            "normal.z"
        ]
    );
    assert_eq!(
        data.channels[6].derived,
        Some(ntc_format::Derivation::NormalZ { x: 3, y: 4 })
    );
    assert_eq!(data.network_channels(), 6);
    for (a, b) in data.mips[2]
        .data
        .chunks(7)
        .zip(stored.mips[2].data.chunks(7))
    {
        assert_eq!(
            [a[0], a[3], a[4], a[5], a[6]],
            [b[0], b[3], b[4], b[6], b[5]]
        );
    }
    assert_eq!(data.network_view().channel_count(), 6);
    // What a derived z costs at best: small for unit normals, large for short ones.
    let unit_psnr = ntc_train::eval::derived_z_psnr(&data, 3, 4, 6);
    let short_psnr =
        ntc_train::eval::derived_z_psnr(&loaded(&short, NormalZ::Derived).unwrap(), 3, 4, 6);
    assert!(
        unit_psnr > 45.0 && short_psnr < 30.0,
        "{unit_psnr} {short_psnr}"
    );

    // Derived without a normal map is a clear error.
    let err = loaded(&none, NormalZ::Derived).unwrap_err().to_string();
    assert!(err.contains("normal map"), "{err}");

    // A compressed material: format 1.2, a network of 6 outputs, 7 channels scored (here
    // and from the files, the same figures), z derived by every decoder.
    let mut o = quick();
    o.load = LoadOptions {
        normal_z: NormalZ::Derived,
        ..LoadOptions::default()
    };
    let c = ntc_train::compress(&unit, &o, |_| {}).unwrap();
    let t = &c.material.texture_set;
    assert_eq!((t.channels.len(), t.network_channels()), (7, 6));
    assert_eq!(c.material.network.layers.last().unwrap().outputs, 6);
    assert_eq!(c.material.minor_version(), 2);
    assert_eq!(c.quality.psnr_per_channel.len(), 7);
    let from_files =
        ntc_train::eval::measure_material("unit", &c.material, c.bytes, &unit).unwrap();
    assert_eq!(from_files.psnr, c.quality.psnr);
    assert_eq!(from_files.psnr_per_channel[6].0, "normal.z");
    // The bits count every channel: the rate is over 7, not 6.
    assert_eq!(
        c.material.bppc().unwrap(),
        ntc_format::bppc(c.bytes, 48, 48, 7)
    );
    for dir in [unit, short, none] {
        let _ = std::fs::remove_dir_all(dir);
    }
}
