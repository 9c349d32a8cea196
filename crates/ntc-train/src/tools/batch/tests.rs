//! The library list, shards and settings hash.

use super::*;
use crate::Options;
use crate::pipeline::profile::Profile;

#[test]
fn shards_parse_and_split_the_library_evenly() {
    assert_eq!("1/4".parse::<Shard>(), Ok(Shard { index: 1, count: 4 }));
    for bad in ["4/4", "1", "a/2", "0/0", "-1/3"] {
        assert!(bad.parse::<Shard>().is_err(), "{bad}");
    }
    let count = 3;
    let mut owners = vec![0; 10];
    for index in 0..count {
        let s = Shard::new(index, count).unwrap();
        for (i, o) in owners.iter_mut().enumerate() {
            *o += usize::from(s.owns(i));
        }
    }
    assert!(owners.iter().all(|&o| o == 1), "{owners:?}");
}

#[test]
fn shards_from_slurm_and_kubernetes() {
    let env = |vars: &'static [(&'static str, &'static str)]| {
        move |k: &str| {
            vars.iter()
                .find(|(n, _)| *n == k)
                .map(|(_, v)| v.to_string())
        }
    };
    let slurm = env(&[
        ("SLURM_ARRAY_TASK_ID", "7"),
        ("SLURM_ARRAY_TASK_MIN", "3"),
        ("SLURM_ARRAY_TASK_STEP", "2"),
        ("SLURM_ARRAY_TASK_COUNT", "4"),
    ]);
    assert_eq!(
        Shard::from_env(slurm).unwrap(),
        Shard { index: 2, count: 4 }
    );
    let k8s = env(&[("JOB_COMPLETION_INDEX", "5"), ("NTC_SHARD_COUNT", "8")]);
    assert_eq!(Shard::from_env(k8s).unwrap(), Shard { index: 5, count: 8 });
    let e = Shard::from_env(env(&[("JOB_COMPLETION_INDEX", "5")])).unwrap_err();
    assert!(format!("{e:#}").contains("NTC_SHARD_COUNT"), "{e:#}");
    let uneven = env(&[
        ("SLURM_ARRAY_TASK_ID", "4"),
        ("SLURM_ARRAY_TASK_MIN", "3"),
        ("SLURM_ARRAY_TASK_STEP", "2"),
        ("SLURM_ARRAY_TASK_COUNT", "4"),
    ]);
    assert!(Shard::from_env(uneven).is_err());
    let e = Shard::from_env(|_| None).unwrap_err();
    assert!(format!("{e:#}").contains("--shard I/N"), "{e:#}");
}

#[test]
fn a_list_sets_defaults_and_per_material_settings() {
    let dir = std::env::temp_dir().join(format!("ntc-batch-list-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let list = dir.join("library.toml");
    std::fs::write(
        &list,
        "time_budget = 30\n[[material]]\ninput = \"b/Rock\"\nprofile = \"2.25\"\n\
         [[material]]\ninput = \"a\"\nname = \"first\"\nsteps = 5\n",
    )
    .unwrap();
    let lib = Library::open(&list, None).unwrap();
    let names: Vec<&str> = lib.entries.iter().map(|e| e.name.as_str()).collect();
    assert_eq!(names, ["Rock", "first"]);
    assert_eq!(lib.entries[0].input, dir.join("b/Rock"));
    assert_eq!(lib.entries[0].overrides.time_budget, Some(30.0));
    let o = lib.entries[0].overrides.apply(&Options::default()).unwrap();
    assert_eq!(o.profile, Profile::P2_25);
    assert_eq!(
        o.train.time_budget,
        Some(std::time::Duration::from_secs(30))
    );
    assert_eq!(lib.entries[1].overrides.steps, Some(5));
    // Unknown keys, repeated and bad names are refused.
    std::fs::write(&list, "[[material]]\ninput = \"a\"\nprofil = \"1.0\"\n").unwrap();
    let e = Library::open(&list, None).unwrap_err();
    assert!(format!("{e:#}").contains("profil"), "{e:#}");
    std::fs::write(
        &list,
        "[[material]]\ninput = \"a\"\n[[material]]\ninput = \"x/a\"\n",
    )
    .unwrap();
    let e = Library::open(&list, None).unwrap_err();
    assert!(format!("{e:#}").contains("two materials"), "{e:#}");
    std::fs::write(&list, "[[material]]\ninput = \"a\"\nname = \"summary\"\n").unwrap();
    assert!(Library::open(&list, None).is_err());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_settings_hash_ignores_threads_only() {
    let a = Options::default();
    let mut b = a.clone();
    b.train.threads = a.train.threads + 3;
    assert_eq!(settings_hash(&a), settings_hash(&b));
    b.train.seed += 1;
    assert_ne!(settings_hash(&a), settings_hash(&b));
    let mut c = a.clone();
    c.profile = Profile::P0_5;
    assert_ne!(settings_hash(&a), settings_hash(&c));
}
