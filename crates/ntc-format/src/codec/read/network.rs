//! The `MLPW` section: the architecture and weight precision, every layer's header, then
//! each layer's weights and biases (for int8, its input quantization and row scales too).

use super::cursor::Cursor;
use crate::codec::validate::{check_layer_count, check_layer_width};
use crate::error::{Error, Result};
use crate::limits::Budget;
use crate::model::*;

/// A layer's header: its shape, activation and (int8 only) the inputs that stay f32.
#[derive(Clone, Copy)]
struct LayerHeader {
    inputs: u32,
    outputs: u32,
    activation: Activation,
    float_inputs: u32,
}

/// `MLPW`: the network.
pub(super) fn read_network(c: &mut Cursor<'_>, budget: &mut Budget) -> Result<Network> {
    let precision = read_precision(c)?;
    let layer_count = usize::from(c.u8("layer count")?);
    c.reserved(1, "network reserved byte")?;
    check_layer_count(layer_count)?;
    let headers = read_layer_headers(c, precision, layer_count)?;
    let mut layers = Vec::with_capacity(layer_count);
    for (i, header) in headers.into_iter().enumerate() {
        let layer = match precision {
            WeightPrecision::F16 | WeightPrecision::F32 => {
                read_float_layer(c, budget, precision, i, header)?
            }
            WeightPrecision::Int8 => read_int8_layer(c, budget, i, header)?,
        };
        layers.push(layer);
    }
    c.finish()?;
    Ok(Network {
        architecture: Architecture::Mlp,
        precision,
        layers,
    })
}

/// The architecture (only the MLP) and the weight precision.
fn read_precision(c: &mut Cursor<'_>) -> Result<WeightPrecision> {
    let arch_code = c.u8("network architecture")?;
    if arch_code != Architecture::Mlp.code() {
        return Err(Error::Unsupported {
            feature: "network architecture",
            value: arch_code.into(),
        });
    }
    let precision_code = c.u8("weight precision")?;
    match precision_code {
        1 => Ok(WeightPrecision::F16),
        2 => Ok(WeightPrecision::F32),
        3 => Ok(WeightPrecision::Int8),
        other => Err(Error::Unsupported {
            feature: "weight precision (1 = f16, 2 = f32, 3 = int8)",
            value: other.into(),
        }),
    }
}

/// The headers of `layer_count` layers at `precision`, each checked as soon as it is read;
/// the weights they declare must fill the rest of the section exactly.
fn read_layer_headers(
    c: &mut Cursor<'_>,
    precision: WeightPrecision,
    layer_count: usize,
) -> Result<Vec<LayerHeader>> {
    let mut headers = Vec::with_capacity(layer_count);
    let mut declared: u64 = 0;
    for i in 0..layer_count {
        let header = read_layer_header(c, precision, i)?;
        declared += precision.layer_bytes(header.inputs, header.outputs, header.float_inputs);
        headers.push(header);
    }
    let remaining = c.remaining();
    if declared != remaining {
        return Err(Error::Inconsistent(format!(
            "the layers declare {declared} bytes of weights and biases, section {} holds {remaining}",
            c.section
        )));
    }
    Ok(headers)
}

/// Layer `i`'s header.
fn read_layer_header(
    c: &mut Cursor<'_>,
    precision: WeightPrecision,
    i: usize,
) -> Result<LayerHeader> {
    let inputs = u32::from(c.u16("layer inputs")?);
    let outputs = u32::from(c.u16("layer outputs")?);
    let act_code = c.u8("layer activation")?;
    // int8 only (1.1): the layer's last inputs that stay f32; a reserved 0 otherwise.
    let float_inputs = if precision == WeightPrecision::Int8 {
        u32::from(c.u8("layer float inputs")?)
    } else {
        c.reserved(1, "layer reserved bytes")?;
        0
    };
    c.reserved(2, "layer reserved bytes")?;
    check_layer_width(i, "inputs", inputs)?;
    check_layer_width(i, "outputs", outputs)?;
    let activation = Activation::from_code(act_code).ok_or(Error::Unsupported {
        feature: "activation function",
        value: act_code.into(),
    })?;
    if float_inputs > inputs {
        return Err(Error::invalid(
            format!("float inputs of layer {i}"),
            float_inputs,
            format!("0..={inputs} (the layer's inputs)"),
        ));
    }
    Ok(LayerHeader {
        inputs,
        outputs,
        activation,
        float_inputs,
    })
}

// Every value becomes an f32 in memory: 4 bytes of the budget each, whatever its size in the
// file.

fn read_f32s(c: &mut Cursor<'_>, budget: &mut Budget, n: u32, what: &str) -> Result<Vec<f32>> {
    let n = budget.take(what, n.into(), 4)?;
    Ok(c.bytes(n * 4, what)?
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect())
}

fn read_f16s(c: &mut Cursor<'_>, budget: &mut Budget, n: u32, what: &str) -> Result<Vec<f32>> {
    let n = budget.take(what, n.into(), 4)?;
    Ok(c.bytes(n * 2, what)?
        .chunks_exact(2)
        .map(|b| half::f16::from_le_bytes([b[0], b[1]]).to_f32())
        .collect())
}

/// Layer `i` of an f16 or f32 network: its weights, then its biases.
fn read_float_layer(
    c: &mut Cursor<'_>,
    budget: &mut Budget,
    precision: WeightPrecision,
    i: usize,
    h: LayerHeader,
) -> Result<Layer> {
    let read = if precision == WeightPrecision::F16 {
        read_f16s
    } else {
        read_f32s
    };
    let weights = read(
        c,
        budget,
        h.inputs * h.outputs,
        &format!("weights of layer {i}"),
    )?;
    let biases = read(c, budget, h.outputs, &format!("biases of layer {i}"))?;
    Ok(Layer {
        inputs: h.inputs,
        outputs: h.outputs,
        activation: h.activation,
        weights,
        biases,
        int8: None,
    })
}

/// Layer `i` of an int8 network: its input scale and offset, its integer weights, the f32
/// weights of its float inputs, its row scales and its biases.
fn read_int8_layer(
    c: &mut Cursor<'_>,
    budget: &mut Budget,
    i: usize,
    h: LayerHeader,
) -> Result<Layer> {
    let weights_what = format!("weights of layer {i}");
    let input_scale = f32::from_le_bytes(
        c.bytes(4, &format!("input scale of layer {i}"))?
            .try_into()
            .expect("4 bytes"),
    );
    let input_offset = i32::from(c.bytes(1, &format!("input offset of layer {i}"))?[0] as i8);
    c.reserved(3, "int8 layer reserved bytes")?;
    let n_int = (h.inputs - h.float_inputs) as usize;
    let ints = c.bytes(n_int * h.outputs as usize, &weights_what)?;
    let floats = read_f32s(c, budget, h.float_inputs * h.outputs, &weights_what)?;
    let n = budget.take(&weights_what, u64::from(n_int as u32 * h.outputs), 4)?;
    let mut weights = Vec::with_capacity(n + floats.len());
    for o in 0..h.outputs as usize {
        weights.extend(
            ints[o * n_int..(o + 1) * n_int]
                .iter()
                .map(|&b| f32::from(b as i8)),
        );
        let f = h.float_inputs as usize;
        weights.extend_from_slice(&floats[o * f..(o + 1) * f]);
    }
    let row_scales = read_f32s(c, budget, h.outputs, &format!("row scales of layer {i}"))?;
    let biases = read_f32s(c, budget, h.outputs, &format!("biases of layer {i}"))?;
    Ok(Layer {
        inputs: h.inputs,
        outputs: h.outputs,
        activation: h.activation,
        weights,
        biases,
        int8: Some(Int8Scales {
            input_scale,
            input_offset,
            row_scales,
            float_inputs: h.float_inputs,
        }),
    })
}
