// A material shader: the library first (ntc shader --lang hlsl --group 1), then this.
cbuffer Frame : register(b0, space0) { uint frame_index; float3 light_dir; };

struct PSInput {
    float4 position : SV_Position;
    float2 uv : TEXCOORD0;
};

float4 ps_main(PSInput input) : SV_Target {
    // Derivatives in uniform control flow, before any branch.
    float2 ddx_uv = ddx(input.uv);
    float2 ddy_uv = ddy(input.uv);
    // Four uniform numbers per pixel and frame; a temporal filter (TAA) averages them out.
    float4 noise = ntc_noise(uint2(input.position.xy), frame_index, 0u);
    NtcTexel t = ntc_sample_stochastic(input.uv, ddx_uv, ddy_uv, noise);
    // Channels in the material's order (ntc info / ntc_material_channel): here albedo
    // (sRGB-encoded) in 0..2 and the normal's x, y, z in 3..5 as n * 0.5 + 0.5.
    float3 albedo = pow(float3(ntc_channel(t, 0u), ntc_channel(t, 1u), ntc_channel(t, 2u)), 2.2);
    float3 n = normalize(float3(ntc_channel(t, 3u), ntc_channel(t, 4u), ntc_channel(t, 5u)) * 2.0 - 1.0);
    return float4(albedo * saturate(dot(n, light_dir)), 1.0);
}
