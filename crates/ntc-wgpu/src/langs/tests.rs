//! Every language at every precision for odd and reference shapes: written, with the
//! public WGSL names, the chosen bindings and nothing left of GLSL's stub.

use super::*;
use crate::tests::shape;

/// The public functions of the WGSL library (names without a trailing digit, which naga
/// keeps in every language).
fn public_functions() -> Vec<&'static str> {
    let library = crate::shader::LIBRARY_WGSL;
    library
        .lines()
        .filter_map(|l| l.strip_prefix("fn "))
        .filter_map(|l| l.split('(').next())
        .filter(|n| !n.ends_with(|c: char| c.is_ascii_digit()))
        .collect()
}

#[test]
fn every_language_writes_library_and_kernel_with_the_wgsl_names() {
    let names = public_functions();
    assert!(names.contains(&"ntc_decode_texel") && names.contains(&"ntc_sample_stochastic"));
    let bindings = Bindings {
        group: 2,
        material: 7,
        latents: 3,
        weights: 9,
        pass: 11,
        output: 12,
        sizes: 13,
    };
    for s in [
        shape(12, 20, 9, &[64, 64]),
        shape(3, 5, 5, &[7, 33]),
        shape(2, 2, 1, &[]),
    ] {
        for lang in Lang::ALL {
            for precision in [Precision::F32, Precision::F16, Precision::Int8] {
                let what = format!("{lang} {precision:?} {s:?}");
                if lang != Lang::SpirV {
                    let lib = shader_library_for(&s, precision, lang, &bindings)
                        .unwrap_or_else(|e| panic!("{what}: {e}"));
                    let text = lib.text().unwrap();
                    for n in &names {
                        assert!(text.contains(&format!("{n}(")), "{what}: no {n}");
                    }
                    assert!(!text.contains("main(") && !text.contains("stub"), "{what}");
                }
                let kernel = decode_kernel_for(&s, precision, lang, &bindings)
                    .unwrap_or_else(|e| panic!("{what} kernel: {e}"));
                check_bindings(lang, &kernel, &what);
            }
        }
    }
}

/// The chosen numbers appear in each language's syntax.
fn check_bindings(lang: Lang, code: &ShaderCode, what: &str) {
    let Some(text) = code.text() else {
        let words = match code {
            ShaderCode::SpirV(w) => w,
            ShaderCode::Text(_) => unreachable!(),
        };
        assert_eq!(words[0], 0x0723_0203, "{what}: SPIR-V magic");
        return;
    };
    let expected: &[&str] = match lang {
        Lang::Wgsl => &["@group(2) @binding(7)", "@group(2) @binding(12)"],
        Lang::Hlsl => &[
            "register(b7, space2)",
            "register(t3, space2)",
            "register(u12, space2)",
            "static const uint NTC_LAYERS",
        ],
        Lang::Glsl => &["binding = 7", "binding = 9", "binding = 12"],
        Lang::Msl => &["[[buffer(7)]]", "[[buffer(12)]]", "[[buffer(13)]]"],
        Lang::SpirV => unreachable!(),
    };
    for e in expected {
        assert!(text.contains(e), "{what}: no {e}\n{text}");
    }
    // Constant arrays are brace lists (Slang rejects naga's constructor calls there).
    if lang == Lang::Hlsl {
        let constructed = text
            .lines()
            .filter(|l| l.starts_with("static const") && l.contains("Construct"));
        assert_eq!(constructed.count(), 0, "{what}");
        assert!(
            text.contains("NTC_LAYER_ACTIVATION[") && text.contains("= {"),
            "{what}"
        );
    }
}

#[test]
fn bad_requests_are_clear_errors() {
    let s = shape(12, 20, 9, &[64, 64]);
    let clash = Bindings {
        latents: 0,
        ..Bindings::default()
    };
    let e = shader_library_for(&s, Precision::F32, Lang::Hlsl, &clash).unwrap_err();
    assert!(e.to_string().contains("must differ"), "{e}");
    let e = shader_library_for(&s, Precision::F32, Lang::SpirV, &Bindings::default());
    assert!(e.unwrap_err().to_string().contains("whole SPIR-V shaders"));
    // GLSL at f16 reads the f16 words and unpacks them (no 16-bit types in naga's GLSL).
    let glsl = shader_library_for(&s, Precision::F16, Lang::Glsl, &Bindings::default());
    let glsl = glsl.unwrap().text().unwrap().to_string();
    assert!(
        glsl.contains("unpackHalf2x16") && !glsl.contains("float16"),
        "{glsl}"
    );
    let e = "cuda".parse::<Lang>().unwrap_err();
    assert!(e.to_string().contains("wgsl, hlsl"), "{e}");
    assert_eq!("SPIRV".parse::<Lang>().unwrap(), Lang::SpirV);
}
