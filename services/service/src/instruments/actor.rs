//! One actor per instrument: a task that owns the instrument's ports (or its simulator), takes
//! runs from the scheduler and homing requests from the API, one at a time. A run streams points
//! into the store in chunks, each committed with the checkpoint after it; pause, stop and abort
//! requests are honoured at the next checkpoint; a device fault pauses the scan with its reason;
//! every exit, panics included, ends the run in the store and puts the instrument in its safe
//! state (axes parked, detector idle).

use super::source::{Device, MeterSource, ScanSource, Simulators, SourceFault, Streamed, Visits};
use super::{ActorCommand, InstrumentConfig};
use crate::calibration::{Calibration, KnownDetector};
use crate::events::EventHub;
use crate::plan::{BsdfPlan, CalibrationPlan, MeterLogPlan, PlanSpec};
use futures::FutureExt;
use gonio_drivers::gonio::BeamReference;
use gonio_store::{
    BsdfPoint, ChunkPoints, Claim, Control, MeterReading, ScanState, Store, StoreError, now_ms,
};
use serde::{Deserialize, Serialize};
use std::panic::AssertUnwindSafe;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;
use tokio::sync::{Notify, mpsc};

/// How long the safe state may take before the instrument is reported in fault.
const SAFE_STATE_BOUND: Duration = Duration::from_secs(60);

/// Where a BSDF run stands after a committed chunk.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BsdfCheckpoint {
    pub incident: usize,
    pub points_in_incident: u64,
    pub incident_complete: bool,
}

/// How a run ended, before it is written down.
#[derive(Debug)]
enum End {
    Completed,
    Control(Control),
    Fault(String),
    /// The run lost its scan (recovered by another start): it must not write anything more.
    Fenced,
    /// The service is stopping: the run ends at the checkpoint it just committed, and the
    /// scan stays `running` for the next start to resume.
    Stopping,
    Store(String),
}

/// A store write that failed: fenced (another start owns the scan), or the store itself.
impl From<StoreError> for End {
    fn from(e: StoreError) -> End {
        match e {
            StoreError::Fenced { .. } => End::Fenced,
            other => End::Store(other.to_string()),
        }
    }
}

struct Run<'a> {
    store: &'a Store,
    hub: &'a EventHub,
    stopping: &'a AtomicBool,
    scan: i64,
    run: i64,
    seq: i64,
    first_point: i64,
}

impl Run<'_> {
    /// Commits a chunk with its checkpoint and, where the plan grows or shrinks as it runs, the
    /// points still to come; a control requested meanwhile ends the run here.
    async fn commit(
        &mut self,
        points: ChunkPoints,
        cp: serde_json::Value,
        remaining: Option<i64>,
    ) -> Result<(), End> {
        let n = points.len() as i64;
        let rec = self
            .store
            .append_chunk(
                self.scan,
                self.run,
                self.seq,
                self.first_point,
                &points,
                Some(&cp),
                remaining,
            )
            .await
            .map_err(End::from)?;
        self.seq += 1;
        self.first_point += n;
        self.hub.notify(self.scan);
        match rec.control {
            Some(c) => Err(End::Control(c)),
            None if self.stopping.load(Ordering::SeqCst) => Err(End::Stopping),
            None => Ok(()),
        }
    }
}

pub async fn run(
    config: InstrumentConfig,
    store: Store,
    hub: EventHub,
    mut rx: mpsc::Receiver<ActorCommand>,
    busy: Arc<AtomicBool>,
    wake: Arc<Notify>,
    stopping: Arc<AtomicBool>,
) {
    let id = config.id.clone();
    let mut device: Option<(Device, Simulators)> = None;
    connect(&config, &store, &mut device).await;
    while let Some(cmd) = rx.recv().await {
        match cmd {
            ActorCommand::Home(reply) => {
                let r = match ensure(&config, &store, &mut device).await {
                    Err(e) => Err(e),
                    Ok(d) => safe_state(d).await.map_err(|e| e.to_string()),
                };
                let _ = reply.send(r);
            }
            ActorCommand::Run(claim) => {
                let span = tracing::info_span!("run", scan_id = claim.scan.id, run_id = claim.run_id, instrument = %id);
                let _ = store
                    .set_instrument_state(&id, "busy", Some(&format!("scan {}", claim.scan.id)))
                    .await;
                let end = {
                    let fut = execute(&config, &store, &hub, &stopping, &mut device, &claim);
                    match AssertUnwindSafe(tracing::Instrument::instrument(fut, span.clone()))
                        .catch_unwind()
                        .await
                    {
                        Ok(end) => end,
                        Err(_) => End::Fault("internal error: the run panicked".into()),
                    }
                };
                let _enter = span.enter();
                let safe = match device.as_mut() {
                    Some((d, _)) => safe_state(d).await.map_err(|e| e.to_string()),
                    None => Err("not reachable".to_string()),
                };
                finish(&store, &hub, &claim, end).await;
                match safe {
                    Ok(()) => {
                        let _ = store.set_instrument_state(&id, "idle", None).await;
                    }
                    Err(e) if device.is_none() => {
                        let _ = store.set_instrument_state(&id, "offline", Some(&e)).await;
                    }
                    Err(e) => {
                        tracing::error!(error = %e, "safe state failed");
                        let _ = store
                            .set_instrument_state(&id, "fault", Some(&format!("safe state: {e}")))
                            .await;
                        device = None; // reopened before the next run
                    }
                }
                drop(_enter);
                busy.store(false, Ordering::SeqCst);
                wake.notify_one();
            }
        }
    }
}

async fn connect(
    config: &InstrumentConfig,
    store: &Store,
    device: &mut Option<(Device, Simulators)>,
) {
    match super::connect::connect(config).await {
        Ok(d) => {
            *device = Some(d);
            let _ = store.set_instrument_state(&config.id, "idle", None).await;
        }
        Err(e) => {
            tracing::warn!(instrument = %config.id, error = %e, "instrument not reachable");
            let _ = store
                .set_instrument_state(&config.id, "offline", Some(&e.to_string()))
                .await;
        }
    }
}

async fn ensure<'d>(
    config: &InstrumentConfig,
    store: &Store,
    device: &'d mut Option<(Device, Simulators)>,
) -> Result<&'d mut Device, String> {
    if device.is_none() {
        connect(config, store, device).await;
    }
    match device.as_mut() {
        Some((d, _)) => Ok(d),
        None => Err(format!("instrument {} is not reachable", config.id)),
    }
}

async fn safe_state(d: &mut Device) -> Result<(), SourceFault> {
    let r = tokio::time::timeout(SAFE_STATE_BOUND, async {
        match d {
            Device::Gonio(g) => g.safe_state().await,
            Device::Luminance(_) | Device::Illuminance(_) => Ok(()),
        }
    })
    .await;
    r.unwrap_or_else(|_| Err(SourceFault::Open("safe state timed out".into())))
}

async fn execute(
    config: &InstrumentConfig,
    store: &Store,
    hub: &EventHub,
    stopping: &AtomicBool,
    device: &mut Option<(Device, Simulators)>,
    claim: &Claim,
) -> End {
    let plan: PlanSpec = match serde_json::from_value(claim.scan.plan.clone()) {
        Ok(p) => p,
        Err(e) => return End::Fault(format!("stored plan unreadable: {e}")),
    };
    let d = match ensure(config, store, device).await {
        Ok(d) => d,
        Err(e) => return End::Fault(e),
    };
    let mut run = Run {
        store,
        hub,
        stopping,
        scan: claim.scan.id,
        run: claim.run_id,
        seq: claim.scan.chunks_done,
        first_point: claim.scan.points_done,
    };
    match (plan, d) {
        (PlanSpec::Bsdf(p), Device::Gonio(g)) => {
            run_bsdf(&mut run, g.as_mut(), &p, claim, config).await
        }
        (PlanSpec::Calibration(p), Device::Gonio(g)) => {
            run_calibration(&mut run, g.as_mut(), &p, claim, config).await
        }
        (PlanSpec::MeterLog(p), Device::Luminance(m)) => run_meter(&mut run, m, &p, claim).await,
        (PlanSpec::MeterLog(p), Device::Illuminance(m)) => run_meter(&mut run, m, &p, claim).await,
        (p, d) => End::Fault(format!("a {} plan cannot run on {d:?}", p.kind())),
    }
}

/// A calibration scan: the beam, the dark current and the standard's readings, kept as the
/// scan's calibration (and the standard's readings as its points, BSDF by the calibration it
/// found: a Lambertian standard reads reflectance / pi). Measured again whole when resumed; the
/// points of an earlier run stay.
async fn run_calibration<S: ScanSource>(
    run: &mut Run<'_>,
    src: &mut S,
    plan: &CalibrationPlan,
    claim: &Claim,
    config: &InstrumentConfig,
) -> End {
    let readings = match src.calibrate(plan).await {
        Ok(r) => r,
        Err(e) => return End::Fault(format!("calibrating: {e}")),
    };
    let simulated = src.simulated_calibration();
    let cal = match crate::calibration::from_readings(
        config,
        claim.scan.id,
        plan,
        &readings,
        simulated,
    ) {
        Ok(c) => c,
        Err(e) => return End::Fault(e),
    };
    tracing::info!(dark_current_a = cal.dark_current_a, detector_solid_angle_sr = cal.detector_solid_angle_sr,
                   spread = ?cal.standard_spread, "calibration measured");
    if let Err(e) = run
        .store
        .set_calibration(run.scan, run.run, None, &cal.to_json())
        .await
    {
        return e.into();
    }
    if claim.scan.points_done == 0 && !readings.standard.is_empty() {
        let points = readings
            .standard
            .iter()
            .map(|r| BsdfPoint {
                incident_index: 0,
                theta_in_deg: 0.0,
                phi_in_deg: 0.0,
                theta_out_deg: r.theta_out_deg,
                phi_out_deg: r.phi_out_deg,
                bsdf_per_sr: r.relative_per_cos / cal.detector_solid_angle_sr,
            })
            .collect();
        if let Err(end) = run
            .commit(
                ChunkPoints::Bsdf(points),
                serde_json::json!({"calibrated": true}),
                None,
            )
            .await
        {
            return end;
        }
    }
    End::Completed
}

/// The calibration a BSDF scan's run normalises with, written on the scan by its first run.
async fn calibration_of(
    run: &Run<'_>,
    simulated: Option<KnownDetector>,
    plan: &BsdfPlan,
    claim: &Claim,
    config: &InstrumentConfig,
) -> Result<Calibration, End> {
    crate::calibration::resolve(run.store, config, &claim.scan, plan.band, simulated)
        .await
        .map_err(End::Fault)
}

/// Writes on the scan the calibration it is normalised with, when its first run has taken the
/// beam reference, and again when a later run's reference is less certain: the scan keeps the
/// largest of its runs' reference errors (a calibration scan's own, which the first run
/// resolved, is not this scan's beam).
async fn record_calibration(
    run: &Run<'_>,
    claim: &Claim,
    mut cal: Calibration,
    reference: &BeamReference,
) -> Result<(), End> {
    let first = claim.scan.calibration.is_none();
    let stored = if first {
        None
    } else {
        cal.reference_relative_error
    };
    let largest = match (stored, reference.relative_error) {
        (Some(a), Some(b)) => Some(a.max(b)),
        (a, b) => a.or(b),
    };
    if first || largest != stored {
        cal.reference_relative_error = largest;
        run.store
            .set_calibration(run.scan, run.run, cal.calibration_scan_id, &cal.to_json())
            .await
            .map_err(End::from)?;
        tracing::info!(calibration = %cal.name(), reference_relative_error = ?largest, "scan calibrated");
    }
    Ok(())
}

/// A BSDF scan's run; when its last incident direction is stored, what the readings say of
/// themselves is written on the scan.
async fn run_bsdf<S: ScanSource>(
    run: &mut Run<'_>,
    src: &mut S,
    plan: &BsdfPlan,
    claim: &Claim,
    config: &InstrumentConfig,
) -> End {
    match measure_bsdf(run, src, plan, claim, config).await {
        End::Completed => match record_checks(run).await {
            Ok(()) => End::Completed,
            Err(end) => end,
        },
        end => end,
    }
}

/// The checks at ingest of every incident direction and exit side the scan read
/// (`gonio_core::fit::ingest::check_set`), kept in the scan's record with a `checks` event.
async fn record_checks(run: &Run<'_>) -> Result<(), End> {
    let Some(scan) = run.store.get_scan(run.scan).await.map_err(End::from)? else {
        return Err(End::Fenced);
    };
    let (_, scans) = gonio_workers::worker::incident_scans(run.store, &scan)
        .await
        .map_err(End::from)?;
    let checks = tokio::task::spawn_blocking(move || {
        gonio_core::fit::ingest::check_set(&gonio_core::measure::MeasurementSet {
            sample_name: None,
            scans,
        })
    })
    .await
    .map_err(|e| End::Fault(format!("checking the readings: {e}")))?;
    let faults: usize = checks.iter().map(|c| c.faults.len()).sum();
    let incomplete = checks.iter().filter(|c| !c.fits()).count();
    if faults > 0 || incomplete > 0 {
        tracing::warn!(
            faults,
            incomplete,
            "the readings fail their checks at ingest"
        );
    }
    let json = serde_json::json!({
        "fits": incomplete == 0,
        "incomplete": incomplete,
        "faults": faults,
        "scans": checks,
    });
    run.store
        .set_checks(run.scan, run.run, &json)
        .await
        .map_err(End::from)?;
    run.hub.notify(run.scan);
    Ok(())
}

async fn measure_bsdf<S: ScanSource>(
    run: &mut Run<'_>,
    src: &mut S,
    plan: &BsdfPlan,
    claim: &Claim,
    config: &InstrumentConfig,
) -> End {
    let cp: Option<BsdfCheckpoint> = claim
        .scan
        .checkpoint
        .clone()
        .and_then(|v| serde_json::from_value(v).ok());
    let (start, mut skip) = match cp {
        None => (0, 0),
        Some(c) if c.incident_complete => (c.incident + 1, 0),
        Some(c) => (c.incident, c.points_in_incident),
    };
    if start >= plan.incident.len() {
        return End::Completed;
    }
    let simulated = src.simulated_calibration();
    let cal = match calibration_of(run, simulated, plan, claim, config).await {
        Ok(c) => c,
        Err(end) => return end,
    };
    let reference = match src.prepare(&cal).await {
        Ok(r) => r,
        Err(e) => return End::Fault(format!("preparing: {e}")),
    };
    if let Err(end) = record_calibration(run, claim, cal, &reference).await {
        return end;
    }
    // The points still to come after a commit: the current direction's planned exits not yet
    // visited (it adds its peaks' patches and steered batches as it goes, and an exit the
    // detector cannot reach is visited without a point), and every later direction's first
    // pass, less the exits it will skip.
    let first_pass = plan.first_pass_len();
    let readable = plan.readable_first_passes(&config.kinematics());
    let later = |index: usize| readable[index + 1..].iter().sum::<usize>() as i64;
    for index in start..plan.incident.len() {
        let (tx, mut rx) = mpsc::unbounded_channel::<Streamed>();
        let mut visits = Visits {
            visited: 0,
            planned: first_pass,
        };
        // A resumed incident direction takes the points already stored again (its peaks and its
        // steering follow from them) without measuring them, and does not store them twice.
        let stored = if skip > 0 {
            match stored_points(run, index).await {
                Ok(p) => p,
                Err(end) => return end,
            }
        } else {
            Vec::new()
        };
        let mut stored_in_incident = skip;
        let mut to_skip = skip;
        skip = 0;
        let mut buffer: Vec<BsdfPoint> = Vec::with_capacity(plan.chunk_points);
        let engine = src.scan_incident(plan, index, stored, tx);
        tokio::pin!(engine);
        let mut result: Option<Result<(), SourceFault>> = None;
        loop {
            tokio::select! {
                r = &mut engine, if result.is_none() => result = Some(r),
                p = rx.recv() => match p {
                    None => break,
                    Some(Streamed::Estimate { estimated_error, points }) => {
                        let e = serde_json::json!({"incident": index, "estimated_error": estimated_error, "points": points});
                        if let Err(e) = run.store.record_estimate(run.scan, run.run, &e).await {
                            return e.into();
                        }
                        run.hub.notify(run.scan);
                    }
                    Some(Streamed::Point(_, v)) if to_skip > 0 => {
                        to_skip -= 1;
                        visits = v;
                    }
                    Some(Streamed::Point(p, v)) => {
                        buffer.push(p);
                        visits = v;
                        stored_in_incident += 1;
                        if buffer.len() >= plan.chunk_points {
                            let cp = BsdfCheckpoint { incident: index, points_in_incident: stored_in_incident, incident_complete: false };
                            let points = ChunkPoints::Bsdf(std::mem::take(&mut buffer));
                            let remaining = visits.remaining() as i64 + later(index);
                            if let Err(end) = run.commit(points, checkpoint_json(cp), Some(remaining)).await {
                                return end;
                            }
                        }
                    }
                },
            }
        }
        let result = match result {
            Some(r) => r,
            None => engine.await,
        };
        let complete = result.is_ok();
        let cp = BsdfCheckpoint {
            incident: index,
            points_in_incident: stored_in_incident,
            incident_complete: complete,
        };
        // What was measured before a fault is kept; a completed direction always closes with a
        // chunk (possibly empty), so the checkpoint says it is complete.
        if complete || !buffer.is_empty() {
            let points = ChunkPoints::Bsdf(std::mem::take(&mut buffer));
            let here = if complete {
                0
            } else {
                visits.remaining() as i64
            };
            if let Err(end) = run
                .commit(points, checkpoint_json(cp), Some(here + later(index)))
                .await
            {
                return end;
            }
        }
        if let Err(e) = result {
            return End::Fault(format!("incident direction {index}: {e}"));
        }
    }
    End::Completed
}

/// The points stored so far of incident direction `index` (an interrupted run's).
async fn stored_points(run: &Run<'_>, index: usize) -> Result<Vec<BsdfPoint>, End> {
    let mut out = Vec::new();
    for c in run.store.chunks(run.scan).await.map_err(End::from)? {
        if let ChunkPoints::Bsdf(p) = c.points {
            out.extend(p.into_iter().filter(|p| p.incident_index as usize == index));
        }
    }
    Ok(out)
}

fn checkpoint_json<T: Serialize>(cp: T) -> serde_json::Value {
    serde_json::to_value(cp).unwrap_or_default()
}

async fn run_meter<M: MeterSource>(
    run: &mut Run<'_>,
    m: &mut M,
    plan: &MeterLogPlan,
    claim: &Claim,
) -> End {
    let total = plan.readings();
    let mut done = claim.scan.points_done.max(0) as u64;
    let first_of_run = done;
    let started_ms = claim.scan.started_ms.unwrap_or_else(now_ms);
    let run_start = tokio::time::Instant::now();
    let interval = Duration::from_millis(plan.interval_ms);
    let mut buffer = Vec::with_capacity(plan.chunk_points);
    while done < total {
        let due = run_start + interval * (done - first_of_run) as u32;
        tokio::time::sleep_until(due).await;
        let value = match m.read().await {
            Ok(v) => v,
            Err(e) => {
                if !buffer.is_empty() {
                    let points = ChunkPoints::Meter(std::mem::take(&mut buffer));
                    if let Err(end) = run
                        .commit(points, serde_json::json!({ "readings": done }), None)
                        .await
                    {
                        return end;
                    }
                }
                return End::Fault(format!("reading {done}: {e}"));
            }
        };
        buffer.push(MeterReading {
            t_ms: (now_ms() - started_ms) as f64,
            value,
        });
        done += 1;
        if buffer.len() >= plan.chunk_points || done == total {
            let points = ChunkPoints::Meter(std::mem::take(&mut buffer));
            if let Err(end) = run
                .commit(points, serde_json::json!({ "readings": done }), None)
                .await
            {
                return end;
            }
        }
    }
    End::Completed
}

/// Writes the end of a run. A store failure is retried (bounded); a run that still cannot be
/// written stays `running` in the store, and the next start finds it interrupted.
async fn finish(store: &Store, hub: &EventHub, claim: &Claim, end: End) {
    let (state, reason) = match end {
        End::Completed => (ScanState::Completed, None),
        End::Control(Control::Pause) => (ScanState::Paused, Some("pause requested".to_string())),
        End::Control(Control::Stop) => (ScanState::Stopped, Some("stop requested".to_string())),
        End::Control(Control::Abort) => (ScanState::Aborted, Some("abort requested".to_string())),
        End::Fault(r) => {
            tracing::warn!(reason = %r, "device fault: the scan pauses");
            (ScanState::Paused, Some(format!("device fault: {r}")))
        }
        End::Store(r) => {
            tracing::error!(reason = %r, "store failed during the run");
            (ScanState::Paused, Some(format!("store failure: {r}")))
        }
        End::Fenced => {
            tracing::warn!("the run no longer owns its scan; it ends without writing");
            return;
        }
        End::Stopping => {
            tracing::info!(
                "the service stops: the run ends at its last checkpoint, and the next start resumes it"
            );
            hub.notify(claim.scan.id);
            return;
        }
    };
    for attempt in 0..10u32 {
        match store
            .finish_run(claim.scan.id, claim.run_id, state, reason.as_deref())
            .await
        {
            Ok(rec) => {
                tracing::info!(state = %rec.state, points = rec.points_done, "run ended");
                hub.notify(claim.scan.id);
                return;
            }
            Err(StoreError::Fenced { .. }) => return,
            Err(e) => {
                tracing::warn!(attempt, error = %e, "ending the run failed; retrying");
                tokio::time::sleep(Duration::from_millis(100 * u64::from(attempt + 1))).await;
            }
        }
    }
}
