//! The library's pipeline on the repository's real material (`tests/data/PavingStones113_256`,
//! downsampled further so the test is quick): what an asset pipeline that links `ntc-train`
//! gets, and the checks it relies on.

use std::path::PathBuf;

use ntc_train::eval::Codec;
use ntc_train::{Event, Options, profile::Profile};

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
    let c = ntc_train::compress(&set(), &quick(), |e| match e {
        Event::Loaded { maps, data, .. } => loaded = Some((maps, data.width, data.channel_count())),
        Event::Training(p) => last_step = p.step,
    })
    .unwrap();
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
    let data = ntc_train::load::load(
        &ntc_train::load::discover(&set(), &options).unwrap(),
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
