//! `magcli plot`: figures from the CSV files other commands write.
use anyhow::Result;

use crate::cli::PlotArgs;
use crate::exit::usage;
use crate::plot::{self, Series};

/// Reads a CSV with a header into (header, rows).
fn read_csv(path: &std::path::Path) -> Result<(Vec<String>, Vec<Vec<String>>)> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| usage(format!("--input {}: {e}", path.display())))?;
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap_or_default()
        .split(',')
        .map(String::from)
        .collect();
    Ok((
        header,
        lines
            .map(|l| l.split(',').map(String::from).collect())
            .collect(),
    ))
}

fn column(path: &std::path::Path, header: &[String], name: &str) -> Result<usize> {
    header.iter().position(|h| h == name).ok_or_else(|| {
        usage(format!(
            "{}: no column `{name}` (columns: {})",
            path.display(),
            header.join(", ")
        ))
    })
}

fn num(path: &std::path::Path, line: usize, v: &str) -> Result<f64> {
    v.parse::<f64>().map_err(|_| {
        usage(format!(
            "{}:{}: expected a number, found {v:?}",
            path.display(),
            line + 2
        ))
    })
}

/// Runs `magcli plot`.
pub fn run(a: &PlotArgs) -> Result<()> {
    match a.kind.as_str() {
        "map" => {
            let name = a
                .preset
                .as_deref()
                .ok_or_else(|| usage("plot map needs --preset NAME"))?;
            let preset =
                magcore::synth::Preset::from_name(name).map_err(|e| usage(e.to_string()))?;
            let data = magcore::synth::generate(&preset.config(), preset.default_seed())?;
            plot::building_map(&data, &a.out)?;
        }
        "cdf" => {
            let input = a.input.as_ref().ok_or_else(|| {
                usage("plot cdf needs --input ERRORS.csv (e.g. RUN_DIR/test_errors.csv)")
            })?;
            let (h, rows) = read_csv(input)?;
            let c = column(input, &h, "error_m")?;
            let mut e: Vec<f64> = rows
                .iter()
                .enumerate()
                .map(|(i, r)| num(input, i, r.get(c).map_or("", |s| s)))
                .collect::<Result<_>>()?;
            e.sort_by(f64::total_cmp);
            let n = e.len().max(1) as f64;
            let pts = e
                .iter()
                .enumerate()
                .map(|(i, &x)| (x, (i + 1) as f64 / n))
                .collect();
            plot::line_chart(
                &a.out,
                "error CDF",
                "Euclidean error (m)",
                "fraction of windows",
                &[Series::new("test", pts)],
            )?;
        }
        "trajectory" => {
            let input = a
                .input
                .as_ref()
                .ok_or_else(|| usage("plot trajectory needs --input POSITIONS.csv"))?;
            let (h, rows) = read_csv(input)?;
            let (px, py) = (
                column(input, &h, "x").or_else(|_| column(input, &h, "x_pred"))?,
                column(input, &h, "y").or_else(|_| column(input, &h, "y_pred"))?,
            );
            let (tx, ty) = (column(input, &h, "x_true")?, column(input, &h, "y_true")?);
            let mut truth = Vec::new();
            let mut pred = Vec::new();
            for (i, r) in rows.iter().enumerate() {
                let g = |k: usize| num(input, i, r.get(k).map_or("", |s| s));
                truth.push((g(tx)?, g(ty)?));
                pred.push((g(px)?, g(py)?));
            }
            plot::trajectory(&a.out, "predicted vs true positions", &truth, &pred)?;
        }
        "sweep" => {
            let input = a
                .input
                .as_ref()
                .ok_or_else(|| usage("plot sweep needs --input DIR/sweep.csv"))?;
            sweep_chart(input, &a.out)?;
        }
        "threshold-map" => {
            let input = a.input.as_ref().ok_or_else(|| {
                usage(
                    "plot threshold-map needs --input MAP.toml (e.g. docs/threshold-vs-hold.toml)",
                )
            })?;
            crate::threshold_map::run(input, &a.out)?;
        }
        other => {
            return Err(usage(format!(
                "plot: `{other}` is not one of: sweep, cdf, trajectory, map, threshold-map"
            )));
        }
    }
    eprintln!("wrote {}", a.out.display());
    Ok(())
}

/// The sweep's curves: test error against σ per (scenario, input, network), the seed mean
/// with the seed range as a band.
fn sweep_chart(input: &std::path::Path, out: &std::path::Path) -> Result<()> {
    let rows = magcore::sweep::read_rows(input)?;
    let mut keys: Vec<_> = rows
        .iter()
        .map(|r| (r.scenario, r.features, r.model.as_str()))
        .collect();
    keys.sort_by_key(|&(s, f, m)| (s, f.name(), m));
    keys.dedup();
    // Seed mean per curve, the seed range as a band.
    let series: Vec<Series> = keys
        .into_iter()
        .map(|(s, f, m)| Series {
            band: magcore::sweep::curve_band(&rows, s, f, m),
            ..Series::new(
                format!("{s} {f} {m}"),
                magcore::sweep::curve(&rows, s, f, m),
            )
        })
        .collect();
    plot::line_chart(
        out,
        "test error vs rotation σ",
        "σ (degrees)",
        "mean Euclidean error (m)",
        &series,
    )?;
    Ok(())
}
