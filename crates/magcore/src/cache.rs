//! A compact binary cache of [`Trace`]s, so that `magcli prep` and the synthetic presets are
//! read back in a fraction of the time parsing text takes.
//!
//! Layout (little endian): the magic `MAGTRC01`, a `u64` header length, a JSON header
//! (format version, one entry per trace with its metadata, length and which optional
//! streams it has), then for each trace its arrays: `t_s` f64, `mag_ut` and `acc_ms2`
//! f32 x 3, `gyro_rads` f32 x 3 (optional), `pos_m` f64 x 2 (when the header does not say `"pos": false`), `z_m` f32 (optional), attitude
//! f32 x 4 as (i, j, k, w) (optional). Written by hand because no binary serde format is
//! among the project's dependencies and the arrays are plain floats; writes are atomic.
use std::path::Path;

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::trace::{Trace, TraceMeta};

const MAGIC: &[u8; 8] = b"MAGTRC01";
/// Version of the cache format.
pub const CACHE_VERSION: u32 = 1;

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Header {
    version: u32,
    traces: Vec<Entry>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Entry {
    meta: TraceMeta,
    rate_hz: f64,
    n: usize,
    gyro: bool,
    /// Ground-truth positions follow (left out of the header when they do, so a cache of
    /// traces with ground truth is the same bytes as before the flag existed).
    #[serde(default = "yes", skip_serializing_if = "is_true")]
    pos: bool,
    z: bool,
    attitude: bool,
}

fn yes() -> bool {
    true
}

fn is_true(b: &bool) -> bool {
    *b
}

/// Serializes traces to bytes.
pub fn to_bytes(traces: &[Trace]) -> Result<Vec<u8>> {
    let header = Header {
        version: CACHE_VERSION,
        traces: traces
            .iter()
            .map(|t| Entry {
                meta: t.meta.clone(),
                rate_hz: t.rate_hz,
                n: t.len(),
                gyro: t.gyro_rads.is_some(),
                pos: t.pos_m.is_some(),
                z: t.z_m.is_some(),
                attitude: t.world_from_device.is_some(),
            })
            .collect(),
    };
    let json =
        serde_json::to_vec(&header).map_err(|e| Error::data("", format!("cache header: {e}")))?;
    let mut out =
        Vec::with_capacity(16 + json.len() + traces.iter().map(|t| t.len() * 64).sum::<usize>());
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&(json.len() as u64).to_le_bytes());
    out.extend_from_slice(&json);
    let v3 = |out: &mut Vec<u8>, v: &[Vector3<f64>]| {
        for x in v {
            for c in 0..3 {
                out.extend_from_slice(&(x[c] as f32).to_le_bytes());
            }
        }
    };
    for t in traces {
        t.validate()?;
        for x in &t.t_s {
            out.extend_from_slice(&x.to_le_bytes());
        }
        v3(&mut out, &t.mag_ut);
        v3(&mut out, &t.acc_ms2);
        if let Some(g) = &t.gyro_rads {
            v3(&mut out, g);
        }
        for p in t.pos_m.iter().flatten() {
            out.extend_from_slice(&p[0].to_le_bytes());
            out.extend_from_slice(&p[1].to_le_bytes());
        }
        if let Some(z) = &t.z_m {
            for x in z {
                out.extend_from_slice(&(*x as f32).to_le_bytes());
            }
        }
        if let Some(q) = &t.world_from_device {
            for x in q {
                for c in [x.i, x.j, x.k, x.w] {
                    out.extend_from_slice(&(c as f32).to_le_bytes());
                }
            }
        }
    }
    Ok(out)
}

struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
    path: &'a Path,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8]> {
        let end = self
            .pos
            .checked_add(n)
            .filter(|&e| e <= self.bytes.len())
            .ok_or_else(|| {
                Error::data(
                    self.path,
                    format!(
                        "cache truncated at byte {} (needs {} more bytes)",
                        self.pos, n
                    ),
                )
            })?;
        let s = &self.bytes[self.pos..end];
        self.pos = end;
        Ok(s)
    }
    /// `n * k`, or an error when that overflows.
    fn times(&self, n: usize, k: usize) -> Result<usize> {
        n.checked_mul(k)
            .ok_or_else(|| Error::data(self.path, "cache length overflow"))
    }
    /// `n` little-endian numbers of `W` bytes each.
    fn numbers<const W: usize, T>(
        &mut self,
        n: usize,
        from_le: fn([u8; W]) -> T,
    ) -> Result<Vec<T>> {
        let b = self.take(self.times(n, W)?)?;
        Ok(b.chunks_exact(W)
            .map(|c| from_le(c.try_into().expect("chunks_exact gives W bytes")))
            .collect())
    }
    fn f64s(&mut self, n: usize) -> Result<Vec<f64>> {
        self.numbers(n, f64::from_le_bytes)
    }
    fn f32s(&mut self, n: usize) -> Result<Vec<f32>> {
        self.numbers(n, f32::from_le_bytes)
    }
    fn v3(&mut self, n: usize) -> Result<Vec<Vector3<f64>>> {
        let v = self.f32s(self.times(n, 3)?)?;
        Ok(v.chunks_exact(3)
            .map(|c| Vector3::new(c[0] as f64, c[1] as f64, c[2] as f64))
            .collect())
    }
}

/// Parses bytes written by [`to_bytes`]; `path` is only used in error messages.
pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Vec<Trace>> {
    let mut r = Reader {
        bytes,
        pos: 0,
        path,
    };
    if r.take(8)? != MAGIC {
        return Err(Error::data(
            path,
            "not a magloc trace cache (bad magic bytes); delete it to regenerate",
        ));
    }
    let hl = r.take(8)?;
    let hl = u64::from_le_bytes([hl[0], hl[1], hl[2], hl[3], hl[4], hl[5], hl[6], hl[7]]) as usize;
    let header: Header = serde_json::from_slice(r.take(hl)?)
        .map_err(|e| Error::data(path, format!("cache header does not parse: {e}")))?;
    if header.version != CACHE_VERSION {
        return Err(Error::data(
            path,
            format!(
                "cache format version {} but this build reads {CACHE_VERSION}",
                header.version
            ),
        ));
    }
    let mut traces = Vec::with_capacity(header.traces.len());
    for e in header.traces {
        let n = e.n;
        let t_s = r.f64s(n)?;
        let mag_ut = r.v3(n)?;
        let acc_ms2 = r.v3(n)?;
        let gyro_rads = if e.gyro { Some(r.v3(n)?) } else { None };
        let pos_m = if e.pos {
            let pos = r.f64s(r.times(n, 2)?)?;
            Some(pos.chunks_exact(2).map(|c| [c[0], c[1]]).collect())
        } else {
            None
        };
        let z_m = if e.z {
            Some(r.f32s(n)?.into_iter().map(f64::from).collect())
        } else {
            None
        };
        let world_from_device = if e.attitude {
            let q = r.f32s(n * 4)?;
            Some(
                q.chunks_exact(4)
                    .map(|c| {
                        UnitQuaternion::from_quaternion(Quaternion::new(
                            c[3] as f64,
                            c[0] as f64,
                            c[1] as f64,
                            c[2] as f64,
                        ))
                    })
                    .collect(),
            )
        } else {
            None
        };
        let t = Trace {
            meta: e.meta,
            rate_hz: e.rate_hz,
            t_s,
            mag_ut,
            acc_ms2,
            gyro_rads,
            pos_m,
            z_m,
            world_from_device,
        };
        t.validate()
            .and_then(|()| check_optional_streams(&t))
            .map_err(|err| Error::data(path, format!("cache holds an invalid trace: {err}")))?;
        traces.push(t);
    }
    if r.pos != bytes.len() {
        return Err(Error::data(
            path,
            format!(
                "{} trailing bytes after the last trace",
                bytes.len() - r.pos
            ),
        ));
    }
    Ok(traces)
}

/// Checks what [`Trace::validate`] leaves out: finite times, gyroscope, heights and
/// attitudes (a zero quaternion in the file normalizes to NaN).
fn check_optional_streams(t: &Trace) -> Result<()> {
    let bad = |what: &str, i: usize| {
        Err(Error::data(
            &t.meta.source,
            format!("{what} sample {i} is not finite"),
        ))
    };
    if let Some(i) = t.t_s.iter().position(|x| !x.is_finite()) {
        return bad("time", i);
    }
    if let Some(i) = t
        .gyro_rads
        .iter()
        .flatten()
        .position(|v| !v.iter().all(|x| x.is_finite()))
    {
        return bad("gyroscope", i);
    }
    if let Some(i) = t.z_m.iter().flatten().position(|x| !x.is_finite()) {
        return bad("height", i);
    }
    if let Some(i) = t
        .world_from_device
        .iter()
        .flatten()
        .position(|q| !q.coords.iter().all(|x| x.is_finite()))
    {
        return bad("attitude", i);
    }
    Ok(())
}

/// Writes traces to a cache file atomically.
pub fn write_traces(path: &Path, traces: &[Trace]) -> Result<()> {
    crate::durable::write_atomic(path, &to_bytes(traces)?)
}

/// Reads a cache file.
pub fn read_traces(path: &Path) -> Result<Vec<Trace>> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    from_bytes(&bytes, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trace() -> Trace {
        let n = 5;
        Trace {
            meta: TraceMeta {
                dataset: crate::trace::DatasetKind::Synth,
                trial: "1".into(),
                ..Default::default()
            },
            rate_hz: 50.0,
            t_s: (0..n).map(|i| i as f64 / 50.0).collect(),
            mag_ut: (0..n).map(|i| Vector3::new(i as f64, 2.0, -3.5)).collect(),
            acc_ms2: vec![Vector3::new(0.0, 0.0, 9.81); n],
            gyro_rads: Some(vec![Vector3::new(0.1, 0.0, 0.0); n]),
            pos_m: Some((0..n).map(|i| [i as f64 * 0.1, 1.0]).collect()),
            z_m: None,
            world_from_device: Some(vec![UnitQuaternion::identity(); n]),
        }
    }

    #[test]
    fn cache_round_trip_keeps_traces() {
        let t = trace();
        let back =
            from_bytes(&to_bytes(std::slice::from_ref(&t)).unwrap(), Path::new("x")).unwrap();
        assert_eq!(back.len(), 1);
        assert_eq!(back[0].pos_m, t.pos_m);
        assert_eq!(back[0].t_s, t.t_s);
        // Sensor streams are stored as f32.
        let close = |a: &[Vector3<f64>], b: &[Vector3<f64>]| {
            a.iter().zip(b).all(|(x, y)| (x - y).norm() < 1e-6)
        };
        assert!(close(&back[0].mag_ut, &t.mag_ut));
        assert!(close(
            back[0].gyro_rads.as_ref().unwrap(),
            t.gyro_rads.as_ref().unwrap()
        ));
    }

    #[test]
    fn non_finite_optional_streams_are_errors() {
        let mut t = trace();
        t.gyro_rads.as_mut().unwrap()[2].y = f64::NAN;
        let bytes = to_bytes(std::slice::from_ref(&t)).unwrap();
        let e = from_bytes(&bytes, Path::new("c.bin"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("c.bin") && e.contains("gyroscope sample 2 is not finite"),
            "{e}"
        );
        let mut t = trace();
        t.world_from_device.as_mut().unwrap()[1] =
            UnitQuaternion::new_unchecked(Quaternion::new(0.0, 0.0, 0.0, 0.0));
        let bytes = to_bytes(std::slice::from_ref(&t)).unwrap();
        let e = from_bytes(&bytes, Path::new("c.bin"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("attitude sample 1 is not finite"), "{e}");
    }

    #[test]
    fn truncated_cache_is_an_error_at_every_length() {
        let bytes = to_bytes(&[trace()]).unwrap();
        for cut in 0..bytes.len() {
            assert!(
                from_bytes(&bytes[..cut], Path::new("x")).is_err(),
                "cut at {cut}"
            );
        }
    }
}
