//! A small localization service: one shared [`Localizer`] answers concurrent HTTP requests.
//! `POST /locate` with a CSV recording (`t,mx,my,mz,ax,ay,az[,gx,gy,gz][,x,y]`, as
//! `magcore::io::csv` reads it) in the body answers `trace,t_s,x,y`: a fix every second,
//! the same positions as `magcli predict --model RUN_DIR --data FILE.csv --stride 50`.
//! Bad input answers 400 with the reader's message.
//!
//! ```text
//! cargo run --release -p magnet-model --example service -- RUN_DIR 127.0.0.1:8080
//! curl --data-binary @walk.csv http://127.0.0.1:8080/locate
//! ```
//!
//! tiny_http (a dev-dependency only) gives the server; [`serve`] runs `workers` threads that
//! share the server and the localizer (`Localizer` is `Send + Sync`, asserted in the library).
use std::net::SocketAddr;
use std::path::Path;
use std::sync::Arc;

use magcore::io::{ReadOptions, csv};
use magnet_model::Localizer;

/// Samples between fixes on the 50 Hz clock: one a second, as `magcli predict --stride 50`.
pub const STRIDE: usize = 50;

/// The answer to a recording: the CSV text of its fixes, or the reader's or model's error.
pub fn answer(loc: &Localizer, body: &str) -> Result<String, String> {
    let ds = csv::parse_str(body, Path::new("request.csv"), &ReadOptions::default())
        .map_err(|e| e.to_string())?;
    let mut out = String::from("trace,t_s,x,y\n");
    for trace in &ds.traces {
        let id = magcore::pipeline::trace_id(&trace.meta);
        for (t, p) in loc.locate(trace, STRIDE).map_err(|e| e.to_string())? {
            out.push_str(&format!("{id},{t:.3},{:.3},{:.3}\n", p[0], p[1]));
        }
    }
    Ok(out)
}

/// A running service: its address and the handle that stops it.
pub struct Service {
    /// The bound address (port 0 in the request gives a free port).
    pub addr: SocketAddr,
    server: Arc<tiny_http::Server>,
    workers: Vec<std::thread::JoinHandle<()>>,
}

impl Service {
    /// Stops accepting requests and waits for the workers.
    pub fn stop(self) {
        for _ in &self.workers {
            self.server.unblock();
        }
        for w in self.workers {
            let _ = w.join();
        }
    }
}

/// Serves `loc` on `addr` with `workers` threads.
pub fn serve(
    loc: Localizer,
    addr: &str,
    workers: usize,
) -> Result<Service, Box<dyn std::error::Error + Send + Sync>> {
    let server = Arc::new(tiny_http::Server::http(addr)?);
    let addr = server
        .server_addr()
        .to_ip()
        .ok_or("the server is not on an IP address")?;
    let loc = Arc::new(loc);
    let workers = (0..workers.max(1))
        .map(|_| {
            let (server, loc) = (Arc::clone(&server), Arc::clone(&loc));
            std::thread::spawn(move || {
                while let Ok(mut request) = server.recv() {
                    let reply = handle(&loc, &mut request);
                    let _ = request.respond(reply);
                }
            })
        })
        .collect();
    Ok(Service {
        addr,
        server,
        workers,
    })
}

/// One request: `POST /locate` with a recording, anything else 404 or 405.
fn handle(
    loc: &Localizer,
    request: &mut tiny_http::Request,
) -> tiny_http::Response<std::io::Cursor<Vec<u8>>> {
    let text =
        |code: u16, body: String| tiny_http::Response::from_string(body).with_status_code(code);
    if request.url() != "/locate" {
        return text(404, "POST a CSV recording to /locate\n".into());
    }
    if *request.method() != tiny_http::Method::Post {
        return text(405, "use POST\n".into());
    }
    let mut body = String::new();
    if let Err(e) = request.as_reader().read_to_string(&mut body) {
        return text(400, format!("the body is not UTF-8 text: {e}\n"));
    }
    match answer(loc, &body) {
        Ok(csv) => text(200, csv),
        Err(e) => text(400, format!("{e}\n")),
    }
}

#[allow(dead_code)] // the loopback test includes this file as a module and calls `serve`
fn main() -> std::process::ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (run, addr) = match args.as_slice() {
        [run] => (run.as_str(), "127.0.0.1:8080"),
        [run, addr] => (run.as_str(), addr.as_str()),
        _ => {
            eprintln!("usage: service RUN_DIR [ADDR, default 127.0.0.1:8080]");
            return std::process::ExitCode::from(2);
        }
    };
    let loc = match Localizer::load(run) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("error: {e}");
            return std::process::ExitCode::from(2);
        }
    };
    let workers = std::thread::available_parallelism().map_or(2, |n| n.get());
    match serve(loc, addr, workers) {
        Ok(s) => {
            eprintln!(
                "serving {} on http://{}/locate with {workers} workers",
                run, s.addr
            );
            for w in s.workers {
                let _ = w.join();
            }
            std::process::ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {addr}: {e}");
            std::process::ExitCode::from(2)
        }
    }
}
