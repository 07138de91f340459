//! Helpers of the ONNX round-trip tests (tests/roundtrip.rs): run an exported model in
//! tract-onnx.
use tract_onnx::prelude::*;

/// Runs the ONNX model `onnx` in tract on one input `[batch, channels, window]`
/// (row-major `input`) and returns its first output, flattened.
pub fn run_tract(onnx: &[u8], shape: [usize; 3], input: &[f32]) -> TractResult<Vec<f32>> {
    let model = tract_onnx::onnx()
        .model_for_read(&mut &onnx[..])?
        .into_optimized()?
        .into_runnable()?;
    let x = Tensor::from_shape(&shape, input)?;
    let out = model.run(tvec!(x.into()))?;
    let y = out
        .first()
        .ok_or_else(|| TractError::msg("model has no output"))?
        .to_plain_array_view::<f32>()?;
    Ok(y.iter().copied().collect())
}
