// ntc_mlp_int8.wgsl: the network of ntc_decode.wgsl for int8 weights (docs/FORMAT.md §6.4),
// on packed 8-bit integer dot products (WGSL's packed_4x8_integer_dot_product: DP4a-class
// instructions where the GPU has them, a few integer operations where it does not).
// `ntc_wgpu::shader_library` appends it to the library; see ntc_decode.wgsl's header.
//
// Weight buffer (ntc_wgpu's NetworkShape::int8_placements), in vec4<u32> units, per layer:
//   4 * out4 rows of in16 vec4s: the int8 weights, 4 to a u32 (input 4k + j in byte j of
//     word k), inputs and rows zero-padded (to 16 and to 4);
//   at NTC_LAYER_SCALES[l]: out4 vec4s of row scales (f32 bits), out4 of biases (f32 bits),
//     out4 of corrections (i32: -offset * the sum of the row's weights), one vec4
//     (input scale as f32 bits, input offset as i32, 0, 0), then out4 x NTC_LAYER_FLOATS[l]
//     vec4s: the weights of the last inputs, which stay f32 (four outputs each).
//
// With q = clamp(round(x * scale) + offset, -127, 127) packed four to a u32, a row's exact
// integer sum of w * (q - offset) is the sum of dot4I8Packed(w, q) plus the correction (the
// float inputs' columns hold zero weights there, so their q does not count).

fn ntc_mlp(x: ptr<function, array<vec4<NtcFloat>, NTC_MAX4>>) {
    var y: array<vec4<f32>, NTC_MAX4>;
    var q: array<vec4<u32>, NTC_MAX16>;
    for (var l = 0u; l < NTC_LAYERS; l++) {
        let in16 = NTC_LAYER_IN16[l];
        let out4 = NTC_LAYER_OUT4[l];
        let w = NTC_LAYER_WEIGHTS[l];
        let s = NTC_LAYER_SCALES[l];
        let params = ntc_weights[s + 3u * out4];
        let scale = bitcast<f32>(params.x);
        let offset = f32(bitcast<i32>(params.y));
        for (var i = 0u; i < in16; i++) {
            var packed: vec4<u32>;
            for (var k = 0u; k < 4u; k++) {
                let v = round((*x)[4u * i + k] * scale) + offset;
                packed[k] = pack4xI8(vec4<i32>(clamp(v, vec4<f32>(-127.0), vec4<f32>(127.0))));
            }
            q[i] = packed;
        }
        for (var o = 0u; o < out4; o++) {
            var acc = bitcast<vec4<i32>>(ntc_weights[s + 2u * out4 + o]);
            for (var r = 0u; r < 4u; r++) {
                let row = w + (o * 4u + r) * in16;
                var sum = 0i;
                for (var i = 0u; i < in16; i++) {
                    let wv = ntc_weights[row + i];
                    let qv = q[i];
                    sum += dot4I8Packed(wv.x, qv.x) + dot4I8Packed(wv.y, qv.y)
                        + dot4I8Packed(wv.z, qv.z) + dot4I8Packed(wv.w, qv.w);
                }
                acc[r] += sum;
            }
            let row_scale = bitcast<vec4<f32>>(ntc_weights[s + o]);
            // The float inputs onto the bias, fused, inputs ascending (docs/FORMAT.md §6.4).
            var t = bitcast<vec4<f32>>(ntc_weights[s + out4 + o]);
            let floats = NTC_LAYER_FLOATS[l];
            for (var j = 0u; j < floats; j++) {
                let i = NTC_LAYER_INTS[l] + j;
                let w = bitcast<vec4<f32>>(ntc_weights[s + 3u * out4 + 1u + o * floats + j]);
                t = fma(w, vec4<f32>((*x)[i / 4u][i % 4u]), t);
            }
            var v = vec4<f32>(acc) * row_scale + t;
            if NTC_LAYER_ACTIVATION[l] == 1u {
                v = ntc_hard_gelu4(v);
            }
            y[o] = v;
        }
        for (var o = 0u; o < out4; o++) {
            (*x)[o] = y[o];
        }
    }
}
