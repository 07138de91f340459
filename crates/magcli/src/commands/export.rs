//! `magcli export`: ONNX export of a trained network (needs the cargo feature `onnx`).
use anyhow::Result;

use crate::cli::ExportArgs;

/// Runs `magcli export`.
#[cfg(feature = "onnx")]
pub fn run(a: &ExportArgs) -> Result<()> {
    use anyhow::Context;
    if a.batch == 0 {
        return Err(crate::exit::usage("--batch must be at least 1"));
    }
    let onnx = magnet_model::onnx::export_run_dir(&a.model, &a.onnx, a.batch)
        .with_context(|| format!("exporting {} to ONNX", a.model.display()))?;
    println!(
        "wrote {}: input {:?} f32 raw features, output {:?} f32 (x, y) m, {} bytes",
        a.onnx.display(),
        onnx.input_shape(),
        onnx.output_shape(),
        onnx.as_bytes().len()
    );
    Ok(())
}

/// Runs `magcli export`: this build has no ONNX support (exit code 2).
#[cfg(not(feature = "onnx"))]
pub fn run(_: &ExportArgs) -> Result<()> {
    Err(crate::exit::usage(
        "this magcli was built without ONNX export; rebuild with \
         `cargo build --release -p magcli --features onnx`",
    ))
}
