//! Shader validation with naga, and binding reflection against the Rust layouts.

use naga::valid::{Capabilities, ValidationFlags, Validator};

use std::mem::offset_of;

use crate::decode::{TextureEncoding, buffer_kernel};
use crate::pass::{PASS_WGSL, PassUniform, WORKGROUP, textures_kernel};
use crate::shader::{Precision, bind_group_layout_entries, library_source as shader_library};
use crate::shape::{LayerShape, NetworkShape};
use crate::uniform::{LevelUniform, MATERIAL_UNIFORM_SIZE, MaterialUniform};

/// A network of `hidden` layers (hard GELU) and `channels` outputs over `c0 + c1` latents.
pub(crate) fn shape(c0: u32, c1: u32, channels: u32, hidden: &[u32]) -> NetworkShape {
    let mut layers = Vec::new();
    let mut inputs = ntc_format::input_len(c0, c1);
    for &h in hidden {
        layers.push(LayerShape {
            inputs,
            outputs: h,
            hard_gelu: true,
            // As the trainer's int8 layer 0 (the LOD stays f32); ignored by float libraries.
            float_inputs: u32::from(layers.is_empty()),
        });
        inputs = h;
    }
    layers.push(LayerShape {
        inputs,
        outputs: channels,
        hard_gelu: false,
        float_inputs: u32::from(layers.is_empty()),
    });
    NetworkShape {
        g0_channels: c0,
        g1_channels: c1,
        channels,
        layers,
    }
}

/// The reference profiles' shapes with 9 channels, and odd ones (nothing a multiple of 4, a
/// single layer, the 16-channel maximum).
fn shapes() -> Vec<NetworkShape> {
    vec![
        shape(8, 12, 9, &[64, 64]),
        shape(12, 20, 9, &[64, 64]),
        shape(12, 10, 9, &[64, 64]),
        shape(16, 12, 9, &[64, 64]),
        shape(3, 5, 5, &[7, 33]),
        shape(2, 2, 1, &[]),
        shape(16, 16, 16, &[256, 128, 64]),
    ]
}

fn validate(source: &str, precision: Precision) -> naga::Module {
    let module = match naga::front::wgsl::parse_str(source) {
        Ok(m) => m,
        Err(e) => panic!("{}", e.emit_to_string(source)),
    };
    let caps = match precision {
        Precision::F32 | Precision::Int8 => Capabilities::empty(),
        Precision::F16 => Capabilities::SHADER_FLOAT16,
    };
    if let Err(e) = Validator::new(ValidationFlags::all(), caps).validate(&module) {
        panic!("{}", e.emit_to_string(source));
    }
    module
}

#[test]
fn every_library_variant_and_kernel_validates() {
    for s in shapes() {
        for precision in [Precision::F32, Precision::F16, Precision::Int8] {
            for group in [0, 1, 3] {
                let lib = shader_library(&s, group, precision);
                validate(&lib, precision);
            }
            let lib = shader_library(&s, 0, precision);
            validate(&buffer_kernel(&lib), precision);
            let all = [
                (TextureEncoding::Srgb8, vec![0, 1, 2]),
                (TextureEncoding::Unorm8, vec![0]),
                (TextureEncoding::Float16, vec![0]),
            ]
            .map(|(e, channels)| (e.storage_format(), channels));
            validate(&textures_kernel(&lib, &all), precision);
        }
    }
}

/// What a binding is, as both sides can say it.
#[derive(Debug, PartialEq)]
enum Kind {
    Uniform { size: u64 },
    ReadOnlyStorage { element_stride: u64 },
}

#[test]
fn library_bindings_read_back_by_naga_equal_the_rust_layout() {
    for precision in [Precision::F32, Precision::F16, Precision::Int8] {
        let entries = bind_group_layout_entries();
        for group in [0, 2] {
            let s = &shapes()[1];
            let module = validate(&shader_library(s, group, precision), precision);
            let mut layouter = naga::proc::Layouter::default();
            layouter.update(module.to_ctx()).unwrap();
            let mut found = Vec::new();
            for (_, var) in module.global_variables.iter() {
                let Some(b) = &var.binding else { continue };
                let kind = match var.space {
                    naga::AddressSpace::Uniform => Kind::Uniform {
                        size: u64::from(layouter[var.ty].size),
                    },
                    naga::AddressSpace::Storage { access } => {
                        assert_eq!(access, naga::StorageAccess::LOAD, "{:?}", var.name);
                        let naga::TypeInner::Array { stride, .. } = module.types[var.ty].inner
                        else {
                            panic!("{:?} is not an array", var.name)
                        };
                        Kind::ReadOnlyStorage {
                            element_stride: u64::from(stride),
                        }
                    }
                    other => panic!("unexpected address space {other:?}"),
                };
                found.push((b.group, b.binding, kind));
            }
            found.sort_by_key(|f| f.1);
            let expected: Vec<_> = entries
                .iter()
                .map(|e| {
                    let wgpu::BindingType::Buffer {
                        ty,
                        min_binding_size,
                        ..
                    } = e.ty
                    else {
                        panic!("not a buffer")
                    };
                    let min = min_binding_size.map_or(0, |m| m.get());
                    let kind = match ty {
                        wgpu::BufferBindingType::Uniform => Kind::Uniform { size: min },
                        // The layout's minimum is a whole number of the shader's elements
                        // (of every precision's): compare it as that element.
                        wgpu::BufferBindingType::Storage { read_only: true } => {
                            let stride = found
                                .iter()
                                .find_map(|f| match f {
                                    (_, b, Kind::ReadOnlyStorage { element_stride })
                                        if *b == e.binding =>
                                    {
                                        Some(*element_stride)
                                    }
                                    _ => None,
                                })
                                .expect("bound in the shader");
                            assert_eq!(min % stride, 0, "{precision:?} binding {}", e.binding);
                            Kind::ReadOnlyStorage {
                                element_stride: stride,
                            }
                        }
                        other => panic!("unexpected {other:?}"),
                    };
                    (group, e.binding, kind)
                })
                .collect();
            assert_eq!(found, expected);
        }
    }
    assert_eq!(MATERIAL_UNIFORM_SIZE, 1120);
}

/// The WGSL struct `name` in `module` as naga lays it out: its size and every member's
/// (name, offset, size).
fn wgsl_layout(module: &naga::Module, name: &str) -> (u32, Vec<(String, u32, u32)>) {
    let mut layouter = naga::proc::Layouter::default();
    layouter.update(module.to_ctx()).unwrap();
    let (handle, ty) = module
        .types
        .iter()
        .find(|(_, t)| t.name.as_deref() == Some(name))
        .unwrap_or_else(|| panic!("no struct {name}"));
    let naga::TypeInner::Struct { members, .. } = &ty.inner else {
        panic!("{name} is not a struct")
    };
    let members = members
        .iter()
        .map(|m| {
            (
                m.name.clone().unwrap_or_default(),
                m.offset,
                layouter[m.ty].size,
            )
        })
        .collect();
    (layouter[handle].size, members)
}

/// A `#[repr(C)]` struct's size and every listed field's (name, offset, size).
macro_rules! rust_layout {
    ($t:ty { $($f:ident),* $(,)? }) => {{
        let zero = <$t as bytemuck::Zeroable>::zeroed();
        (
            size_of::<$t>() as u32,
            vec![$((
                stringify!($f).to_string(),
                offset_of!($t, $f) as u32,
                std::mem::size_of_val(&zero.$f) as u32,
            )),*],
        )
    }};
}

#[test]
fn uniform_structs_match_their_wgsl_twins() {
    for precision in [Precision::F32, Precision::F16, Precision::Int8] {
        let library = shader_library(&shapes()[0], 0, precision);
        let module = validate(&library, precision);
        assert_eq!(
            wgsl_layout(&module, "NtcMaterial"),
            rust_layout!(MaterialUniform {
                size,
                counts,
                level_of_mip,
                levels,
                mapping
            })
        );
        assert_eq!(
            wgsl_layout(&module, "NtcLevel"),
            rust_layout!(LevelUniform { g0, g1, mips })
        );
        let kernel = validate(&buffer_kernel(&library), precision);
        assert_eq!(
            wgsl_layout(&kernel, "NtcPass"),
            rust_layout!(PassUniform { mip, p0, p1, p2 })
        );
    }
    assert_eq!(MATERIAL_UNIFORM_SIZE, size_of::<MaterialUniform>() as u64);
}

#[test]
fn kernels_use_the_dispatch_workgroup_size() {
    let library = shader_library(&shapes()[0], 0, Precision::F32);
    let textures = [(wgpu::TextureFormat::Rgba8Unorm, vec![0])];
    for source in [
        buffer_kernel(&library),
        textures_kernel(&library, &textures),
        // bc-high-adaptive's error pass: its workgroups are counted by the same constant.
        [PASS_WGSL, crate::transcode::adaptive::ERROR_WGSL].concat(),
    ] {
        let module = validate(&source, Precision::F32);
        assert_eq!(module.entry_points.len(), 1);
        assert_eq!(
            module.entry_points[0].workgroup_size,
            [WORKGROUP, WORKGROUP, 1]
        );
    }
}
