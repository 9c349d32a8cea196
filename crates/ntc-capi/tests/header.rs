//! `include/ntc.h` is what cbindgen writes from the crate's source today (regenerate with
//! `NTC_BLESS=1 cargo test -p ntc-capi --test header`).

#[test]
fn the_checked_in_header_is_cbindgens_output() {
    let dir = env!("CARGO_MANIFEST_DIR");
    let config =
        cbindgen::Config::from_file(format!("{dir}/cbindgen.toml")).expect("cbindgen.toml");
    let mut builder = cbindgen::Builder::new().with_config(config);
    for file in ["lib.rs", "codes.rs", "error.rs", "material.rs", "gpu.rs"] {
        builder = builder.with_src(format!("{dir}/src/{file}"));
    }
    let bindings = builder.generate().expect("cbindgen parses the crate");
    let mut generated = Vec::new();
    bindings.write(&mut generated);
    let path = format!("{dir}/include/ntc.h");
    if std::env::var("NTC_BLESS").is_ok_and(|v| v == "1") {
        std::fs::write(&path, &generated).expect("write include/ntc.h");
        return;
    }
    let checked_in = std::fs::read(&path).unwrap_or_default();
    assert!(
        checked_in == generated,
        "include/ntc.h is not cbindgen's output for the current source: run \
         NTC_BLESS=1 cargo test -p ntc-capi --test header, and commit the header"
    );
}
