//! The service example on loopback: concurrent requests get the fixes the library gives
//! (`Localizer::locate` at a stride of 50, what `magcli predict --stride 50` prints).
#![allow(clippy::unwrap_used)] // fixtures built here may panic; the code under test may not
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};

use burn::prelude::Device;
use magcore::normalize::Normalizer;
use magcore::pipeline::Pipeline;
use magcore::window::WindowConfig;
use magnet_model::artifact::ArtifactConfig;
use magnet_model::{Arch, ConvLayer, Localizer};

#[path = "../examples/service.rs"]
mod service;

fn tiny_localizer() -> Localizer {
    let layers = [ConvLayer {
        filters: 4,
        kernel: 3,
        dilation: 1,
    }];
    let network = Arch::S.network(2, Some(&layers)).unwrap();
    let normalizer = Normalizer {
        feat_mean: vec![30.0, -40.0],
        feat_std: vec![10.0, 10.0],
        pos_mean: [5.0, 5.0],
        pos_std: [3.0, 3.0],
    };
    let cfg = ArtifactConfig {
        arch: Arch::S,
        in_channels: 2,
        network: network.clone(),
        pipeline: Pipeline::default(),
        window: WindowConfig { len: 16, stride: 4 },
        normalizer,
    };
    Localizer::from_parts(cfg, network.init_seeded(&Device::flex(), 3)).unwrap()
}

/// A recording without ground truth, `seconds` long at 50 Hz, its field varied by `k`.
fn recording(seconds: usize, k: f64) -> String {
    let mut s = String::from("t,mx,my,mz,ax,ay,az\n");
    for i in 0..seconds * 50 {
        let t = i as f64 / 50.0;
        s.push_str(&format!(
            "{t},{},{},-45,0.1,0.2,9.8\n",
            20.0 + (t * k).sin() * 5.0,
            3.0 + (t * 0.3 * k).cos() * 4.0
        ));
    }
    s
}

/// POSTs `body` to `path` and returns (status, body).
fn post(addr: SocketAddr, path: &str, body: &str) -> (u16, String) {
    let mut c = TcpStream::connect(addr).unwrap();
    write!(
        c,
        "POST {path} HTTP/1.1\r\nHost: {addr}\r\nContent-Type: text/csv\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    )
    .unwrap();
    let mut reply = String::new();
    c.read_to_string(&mut reply).unwrap();
    let status = reply
        .split_whitespace()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap();
    let body = reply
        .split_once("\r\n\r\n")
        .map_or("", |(_, b)| b)
        .to_string();
    (status, body)
}

#[test]
fn concurrent_requests_get_the_fixes_of_the_library() {
    let loc = tiny_localizer();
    let s = service::serve(loc.clone(), "127.0.0.1:0", 3).unwrap();
    let addr = s.addr;
    let bodies: Vec<String> = (0..6).map(|k| recording(12, 0.5 + k as f64)).collect();
    let replies: Vec<(u16, String)> = std::thread::scope(|scope| {
        let handles: Vec<_> = bodies
            .iter()
            .map(|b| scope.spawn(move || post(addr, "/locate", b)))
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for (body, (status, reply)) in bodies.iter().zip(&replies) {
        assert_eq!(*status, 200, "{reply}");
        // The library's own positions, formatted as `magcli predict` does.
        let ds = magcore::io::csv::parse_str(
            body,
            std::path::Path::new("request.csv"),
            &magcore::io::ReadOptions::default(),
        )
        .unwrap();
        let fixes = loc.locate(&ds.traces[0], 50).unwrap();
        let lines: Vec<&str> = reply.lines().skip(1).collect();
        assert_eq!(lines.len(), fixes.len(), "{reply}");
        for (line, (t, p)) in lines.iter().zip(&fixes) {
            assert!(
                line.ends_with(&format!(",{t:.3},{:.3},{:.3}", p[0], p[1])),
                "{line} vs {t} {p:?}"
            );
        }
    }
    // Different recordings, different answers (the requests were not mixed up).
    assert_ne!(replies[0].1, replies[1].1);
    let (status, reply) = post(addr, "/locate", "t,mx\n0,1\n");
    assert_eq!(status, 400);
    assert!(reply.contains("request.csv:1:"), "{reply}");
    assert_eq!(post(addr, "/other", "").0, 404);
    s.stop();
}
