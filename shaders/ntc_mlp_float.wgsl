// ntc_mlp_float.wgsl: the network of ntc_decode.wgsl for f32 and f16 weights (NtcFloat).
// `ntc_wgpu::shader_library` appends it to the library; see ntc_decode.wgsl's header.
//
// Weight buffer (ntc_wgpu's NetworkShape::placements): per layer, 4 * out4 rows of in4
// vec4s (inputs and rows zero-padded to multiples of 4), then out4 vec4s of biases. The
// prelude's `ntc_weight4(i)` reads vec4 `i` (`ntc_weights[i]`, or f16 values unpacked to
// f32 where the language has no 16-bit floats).

// Runs the network in place: `x` holds the input vector (zero-padded to a multiple of 4)
// and receives the outputs. Each layer is act(bias + sum of 4-wide dot products).
fn ntc_mlp(x: ptr<function, array<vec4<NtcFloat>, NTC_MAX4>>) {
    var y: array<vec4<NtcFloat>, NTC_MAX4>;
    for (var l = 0u; l < NTC_LAYERS; l++) {
        let in4 = NTC_LAYER_IN4[l];
        let out4 = NTC_LAYER_OUT4[l];
        let w = NTC_LAYER_WEIGHTS[l];
        let b = NTC_LAYER_BIASES[l];
        for (var o = 0u; o < out4; o++) {
            var acc = ntc_weight4(b + o);
            for (var r = 0u; r < 4u; r++) {
                let row = w + (o * 4u + r) * in4;
                var s = NtcFloat(0.0);
                for (var i = 0u; i < in4; i++) {
                    s += dot(ntc_weight4(row + i), (*x)[i]);
                }
                acc[r] += s;
            }
            if NTC_LAYER_ACTIVATION[l] == 1u {
                acc = ntc_hard_gelu4(acc);
            }
            y[o] = acc;
        }
        for (var o = 0u; o < out4; o++) {
            (*x)[o] = y[o];
        }
    }
}

