//! `gonio-load`: a load generator for the scan service, loopback only and bounded in time.
//! Starts the service in this process (SQLite in a temporary directory, a simulated
//! goniophotometer running a scan throughout), then runs concurrent clients for `--duration-s`:
//! pollers that GET the scan's status in a loop, and streamers that open its event stream from
//! the start (replay, then live) and reconnect with Last-Event-ID. Prints request rates and
//! latency percentiles (p50, p95, p99, max).

use clap::Parser;
use futures::StreamExt;
use gonio_client::Client;
use serde_json::json;
use std::time::{Duration, Instant};

#[derive(Debug, Parser)]
#[command(
    name = "gonio-load",
    about = "Load generator for the gonio scan service (loopback)"
)]
struct Args {
    #[arg(long, default_value_t = 10.0)]
    duration_s: f64,
    /// Clients polling GET /v1/scans/{id}.
    #[arg(long, default_value_t = 32)]
    pollers: usize,
    /// Clients streaming /v1/scans/{id}/events.
    #[arg(long, default_value_t = 8)]
    streamers: usize,
    /// The database (default: SQLite in a temporary directory).
    #[arg(long)]
    database: Option<String>,
}

fn percentile(sorted: &[Duration], p: f64) -> Duration {
    if sorted.is_empty() {
        return Duration::ZERO;
    }
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

fn report(name: &str, mut lat: Vec<Duration>, wall: Duration) {
    lat.sort();
    let ms = |d: Duration| d.as_secs_f64() * 1e3;
    println!(
        "{name:<28} n={:<7} rate={:>8.1}/s  p50={:>7.2} ms  p95={:>7.2} ms  p99={:>7.2} ms  max={:>7.2} ms",
        lat.len(),
        lat.len() as f64 / wall.as_secs_f64(),
        ms(percentile(&lat, 0.50)),
        ms(percentile(&lat, 0.95)),
        ms(percentile(&lat, 0.99)),
        ms(lat.last().copied().unwrap_or_default()),
    );
}

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let dir = std::env::temp_dir().join(format!("gonio-load-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let database = args
        .database
        .clone()
        .unwrap_or_else(|| format!("sqlite://{}", dir.join("gonio.db").display()));
    let toml = format!(
        "listen = \"127.0.0.1:0\"\ndatabase = \"{database}\"\n[[instrument]]\nid = \"gonio-1\"\nkind = \"goniophotometer\"\nport = \"sim://goniophotometer\"\nsettings = {{ sim_speed = 100.0 }}\n"
    );
    let settings = gonio_service::config::Settings::from_toml(&toml, "load.toml")?;
    let service = gonio_service::serve::Service::start(&settings).await?;
    let base = format!("http://{}", service.local_addr()?);
    let store = service.app.store.clone();
    let (_, token) = gonio_service::auth::create_token(
        &store,
        "load",
        &[gonio_service::auth::Scope::Operate],
        None,
    )
    .await?;
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(service.run(async {
        let _ = stop_rx.await;
    }));
    let client = Client::new(&base, &token);
    // A scan that runs for the whole benchmark: 12 incident directions at a 10 degree step.
    let incident: Vec<_> = (0..12)
        .map(|k| json!({"theta_deg": 7.0 * k as f64, "phi_deg": 90.0}))
        .collect();
    let op = client
        .post(
            "/v1/scans",
            &json!({"instrument": "gonio-1", "plan": {"bsdf": {"incident": incident, "coverage": "sphere", "step_deg": 10.0, "chunk_points": 16}}}),
        )
        .await?;
    let id = op["scan"]["id"].as_i64().unwrap_or(1);
    let duration = Duration::from_secs_f64(args.duration_s);
    let start = Instant::now();
    let deadline = start + duration;

    let mut pollers = Vec::new();
    for _ in 0..args.pollers {
        let c = client.clone();
        pollers.push(tokio::spawn(async move {
            let mut lat = Vec::new();
            let mut errors = 0usize;
            while Instant::now() < deadline {
                let t = Instant::now();
                match c.get(&format!("/v1/scans/{id}")).await {
                    Ok(_) => lat.push(t.elapsed()),
                    Err(_) => errors += 1,
                }
            }
            (lat, errors)
        }));
    }
    let mut streamers = Vec::new();
    for _ in 0..args.streamers {
        let c = client.clone();
        streamers.push(tokio::spawn(async move {
            let mut first_event = Vec::new();
            let mut events = 0usize;
            let mut errors = 0usize;
            // Each connection replays from the start, follows live events for a second, and
            // reconnects: every connection is a full replay of the log so far.
            while Instant::now() < deadline {
                let t = Instant::now();
                let Ok(mut s) = c.events(id, 0).await else {
                    errors += 1;
                    continue;
                };
                let mut first = true;
                loop {
                    let left = deadline
                        .min(t + Duration::from_secs(1))
                        .saturating_duration_since(Instant::now());
                    match tokio::time::timeout(left, s.next()).await {
                        Ok(Some(Ok(_))) => {
                            if first {
                                first_event.push(t.elapsed());
                                first = false;
                            }
                            events += 1;
                        }
                        Ok(Some(Err(_))) => {
                            errors += 1;
                            break;
                        }
                        Ok(None) | Err(_) => break,
                    }
                }
            }
            (first_event, events, errors)
        }));
    }
    let (mut poll_lat, mut poll_err) = (Vec::new(), 0);
    for p in pollers {
        let (l, e) = p.await?;
        poll_lat.extend(l);
        poll_err += e;
    }
    let (mut first_lat, mut events, mut stream_err) = (Vec::new(), 0, 0);
    for s in streamers {
        let (l, n, e) = s.await?;
        first_lat.extend(l);
        events += n;
        stream_err += e;
    }
    let wall = start.elapsed();
    let scan = client.get(&format!("/v1/scans/{id}")).await?;
    println!(
        "gonio-load: {} pollers, {} streamers, {:.1} s, loopback, {database}",
        args.pollers,
        args.streamers,
        wall.as_secs_f64()
    );
    report("GET /v1/scans/{id}", poll_lat, wall);
    report("SSE connect->first event", first_lat, wall);
    println!(
        "SSE events received: {events} ({:.0}/s); errors: poll {poll_err}, stream {stream_err}",
        events as f64 / wall.as_secs_f64()
    );
    println!(
        "scan during the run: {} points of {} stored, state {}",
        scan["points_done"], scan["points_total"], scan["state"]
    );
    let _ = stop_tx.send(());
    let _ = tokio::time::timeout(Duration::from_secs(5), server).await;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}
