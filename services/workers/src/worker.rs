//! Workers: claim a fit or generate job, keep its lease alive, do it, and write the result
//! under the job's fencing token. The service runs one in-process; `gonio worker` runs more,
//! on any host that reaches the database. Both use [`Worker::run`].

use crate::bsdf::{BsdfRequest, generate};
use gonio_core::band::SpectralBand;
use gonio_core::fit::symmetry::Symmetry;
use gonio_core::fit::{FitError, FitSettings, fit, read_model, write_model};
use gonio_core::measure::{Colorimetry, IncidentScan, MeasurementSet, Repairs, ScanPoint};
use gonio_store::{
    BsdfPoint, ChunkPoints, FittedModel, JobRecord, NewBsdfFile, ScanState, Store, StoreError,
    incident_groups,
};
use std::time::{Duration, Instant};

/// A test hook, documented as such: a worker sleeps this long (ms) after each claim, still
/// heartbeating, so a test can kill it mid-job deterministically.
pub const PAUSE_AFTER_CLAIM_VAR: &str = "GONIO_TEST_PAUSE_AFTER_CLAIM_MS";

#[derive(Debug, Clone)]
pub struct WorkerOptions {
    /// Who holds the lease: host and process, and a name.
    pub owner: String,
    /// How long a claim lasts without a heartbeat.
    pub lease: Duration,
    /// Wait between claims when there is nothing to do.
    pub poll: Duration,
    pub pause_after_claim: Option<Duration>,
}

/// `host:pid:name`.
pub fn owner_name(name: &str) -> String {
    let host = std::fs::read_to_string("/etc/hostname")
        .ok()
        .map(|h| h.trim().to_string())
        .filter(|h| !h.is_empty())
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_else(|| "host".into());
    format!("{host}:{}:{name}", std::process::id())
}

impl WorkerOptions {
    pub fn new(name: &str) -> WorkerOptions {
        WorkerOptions {
            owner: owner_name(name),
            lease: Duration::from_secs(30),
            poll: Duration::from_millis(200),
            pause_after_claim: std::env::var(PAUSE_AFTER_CLAIM_VAR)
                .ok()
                .and_then(|v| v.parse().ok())
                .map(Duration::from_millis),
        }
    }
}

/// How a job this worker held ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    Done,
    /// An error a retry would repeat; the job is failed with this reason.
    Failed(String),
    /// The lease was lost and the job claimed again: nothing was written.
    Fenced,
}

/// What a worker reports as it goes.
#[derive(Debug, Clone)]
pub enum WorkerEvent {
    Claimed(JobRecord),
    Finished {
        job: JobRecord,
        outcome: Outcome,
        elapsed: Duration,
    },
}

#[derive(Debug, Clone)]
pub struct Worker {
    pub store: Store,
    pub options: WorkerOptions,
}

impl Worker {
    /// Claims and does jobs until `stop` turns true; store errors are logged and retried.
    pub async fn run(
        self,
        mut stop: tokio::sync::watch::Receiver<bool>,
        mut on_event: impl FnMut(&WorkerEvent) + Send,
    ) {
        loop {
            if *stop.borrow() {
                return;
            }
            match self.once(&mut on_event).await {
                Ok(true) => continue,
                Ok(false) => {}
                Err(e) => tracing::warn!(error = %e, "worker: store error; retrying"),
            }
            tokio::select! {
                _ = tokio::time::sleep(self.options.poll) => {}
                _ = stop.changed() => {}
            }
        }
    }

    /// Claims one job and does it; false when there was none.
    pub async fn once(
        &self,
        on_event: &mut (impl FnMut(&WorkerEvent) + Send),
    ) -> Result<bool, StoreError> {
        let lease_ms = self.options.lease.as_millis() as i64;
        let Some(job) = self.store.claim_job(&self.options.owner, lease_ms).await? else {
            return Ok(false);
        };
        on_event(&WorkerEvent::Claimed(job.clone()));
        let started = Instant::now();
        let outcome = self.execute(&job).await?;
        on_event(&WorkerEvent::Finished {
            job,
            outcome,
            elapsed: started.elapsed(),
        });
        Ok(true)
    }

    /// Does a claimed job, heartbeating meanwhile.
    pub async fn execute(&self, job: &JobRecord) -> Result<Outcome, StoreError> {
        let fence = job.fence;
        let lease_ms = self.options.lease.as_millis() as i64;
        let beat = {
            let store = self.store.clone();
            let id = job.id;
            let every = (self.options.lease / 3).max(Duration::from_millis(50));
            tokio::spawn(async move {
                loop {
                    tokio::time::sleep(every).await;
                    match store.heartbeat_job(id, fence, lease_ms).await {
                        Ok(true) => {}
                        Ok(false) => {
                            tracing::warn!(
                                job = id,
                                fence,
                                "lease lost; the result will be refused"
                            );
                            return;
                        }
                        Err(e) => tracing::warn!(job = id, error = %e, "heartbeat failed"),
                    }
                }
            })
        };
        if let Some(p) = self.options.pause_after_claim {
            tokio::time::sleep(p).await;
        }
        let result = match job.kind.as_str() {
            "fit" => self.fit(job).await,
            "generate" => self.generate(job).await,
            other => Err(Work::Failed(format!("unknown job kind {other:?}"))),
        };
        beat.abort();
        let outcome = match result {
            Ok(()) => Outcome::Done,
            Err(Work::Failed(reason)) => match self.store.fail_job(job, fence, &reason).await {
                Ok(()) => Outcome::Failed(reason),
                Err(StoreError::JobFenced { .. }) => Outcome::Fenced,
                Err(e) => return Err(e),
            },
            Err(Work::Store(StoreError::JobFenced { .. })) => Outcome::Fenced,
            Err(Work::Store(e)) => return Err(e),
        };
        Ok(outcome)
    }

    async fn fit(&self, job: &JobRecord) -> Result<(), Work> {
        let model = self
            .store
            .get_model(job.model_id)
            .await?
            .ok_or_else(|| Work::Failed(format!("model {} does not exist", job.model_id)))?;
        let set = measurement_set(&self.store, &model.scan_ids).await?;
        let symmetry = match &model.symmetry {
            None => None,
            Some(s) => {
                Some(Symmetry::parse(s).ok_or_else(|| Work::Failed(format!("symmetry {s:?}")))?)
            }
        };
        let settings = FitSettings {
            symmetry,
            ..FitSettings::default()
        };
        let points = set.point_count() as i64;
        // The stored scan each of the set's scans came from, to name it when the fit refuses it.
        let stored: Vec<String> = set
            .scans
            .iter()
            .map(|s| {
                s.metadata
                    .iter()
                    .find(|(k, _)| k == "gonio_scan")
                    .map_or_else(String::new, |(_, v)| v.clone())
            })
            .collect();
        let started = Instant::now();
        let (model_fit, reports) = tokio::task::spawn_blocking(move || fit(&set, &settings))
            .await
            .map_err(|e| Work::Failed(format!("the fit panicked: {e}")))?
            .map_err(|e| match &e {
                FitError::Incomplete { scan, .. } => Work::Failed(format!(
                    "fit: stored scan {}: {e} (its plan's \"partial\": true)",
                    stored.get(*scan).map_or("?", String::as_str)
                )),
                _ => Work::Failed(format!("fit: {e}")),
            })?;
        let fit_ms = started.elapsed().as_millis() as i64;
        let fitted = fitted_model(&model_fit, &reports, points, fit_ms)
            .map_err(|e| Work::Failed(e.to_string()))?;
        Ok(self.store.complete_fit(job, job.fence, &fitted).await?)
    }

    async fn generate(&self, job: &JobRecord) -> Result<(), Work> {
        let request: BsdfRequest = serde_json::from_value(job.request.clone())
            .map_err(|e| Work::Failed(format!("request: {e}")))?;
        let gmod = self
            .store
            .model_gmod(job.model_id)
            .await?
            .ok_or_else(|| Work::Failed(format!("model {} is not fitted", job.model_id)))?;
        // A scene the request names: its stored profile, parsed as when it was stored.
        let scene = match request.scene {
            None => None,
            Some(id) => {
                let record = self
                    .store
                    .get_scene(id)
                    .await?
                    .ok_or_else(|| Work::Failed(format!("scene {id} does not exist")))?;
                Some(
                    gonio_core::scene::Scene::from_toml_str(&record.profile_toml)
                        .map_err(|e| Work::Failed(format!("scene {id}: {e}")))?,
                )
            }
        };
        let started = Instant::now();
        let generated = tokio::task::spawn_blocking(move || {
            let model = read_model(&mut gmod.as_slice()).map_err(|e| e.to_string())?;
            generate(&model, &request, scene.as_ref()).map_err(|e| e.to_string())
        })
        .await
        .map_err(|e| Work::Failed(format!("generation panicked: {e}")))?
        .map_err(Work::Failed)?;
        let file = NewBsdfFile {
            qa: serde_json::json!({"gate": generated.gate, "report": generated.qa}),
            errors: serde_json::json!({"totals": generated.totals, "generation": generated.stats,
                                       "derived": generated.derived}),
            qa_passed: generated.gate.passed,
            run_ms: started.elapsed().as_millis() as i64,
            sha256: generated.sha256,
            bytes: generated.bytes,
        };
        Ok(self.store.complete_generate(job, job.fence, &file).await?)
    }
}

/// A fitted model as the store keeps it.
pub fn fitted_model(
    model: &gonio_core::fit::Model,
    reports: &[gonio_core::fit::FitReport],
    points: i64,
    fit_ms: i64,
) -> std::io::Result<FittedModel> {
    let mut gmod = Vec::new();
    write_model(model, &mut gmod)?;
    let metadata: serde_json::Map<String, serde_json::Value> = model
        .metadata
        .iter()
        .map(|(k, v)| (k.clone(), v.clone().into()))
        .collect();
    Ok(FittedModel {
        gmod_sha256: gonio_store::sha256_hex(&gmod),
        gmod,
        fit_report: serde_json::to_value(reports).unwrap_or_default(),
        metadata: metadata.into(),
        points,
        fit_ms,
    })
}

enum Work {
    Failed(String),
    Store(StoreError),
}

impl From<StoreError> for Work {
    fn from(e: StoreError) -> Self {
        Work::Store(e)
    }
}

/// Readings taken twice at one exit direction (the first pass and a peak's refinement both
/// visit the specular direction) become one, their mean: the fit's triangulation and peak width
/// need distinct directions.
fn merge_repeats(points: Vec<ScanPoint>) -> Vec<ScanPoint> {
    let mut out: Vec<ScanPoint> = Vec::with_capacity(points.len());
    let mut counts: Vec<f64> = Vec::with_capacity(points.len());
    let mut seen = std::collections::HashMap::new();
    for p in points {
        let key = (p.theta_out_deg.to_bits(), p.phi_out_deg.to_bits());
        match seen.get(&key) {
            Some(&i) => {
                let q: &mut ScanPoint = &mut out[i];
                let n: &mut f64 = &mut counts[i];
                q.bsdf_per_sr = (q.bsdf_per_sr * *n + p.bsdf_per_sr) / (*n + 1.0);
                *n += 1.0;
            }
            None => {
                seen.insert(key, out.len());
                out.push(p);
                counts.push(1.0);
            }
        }
    }
    out
}

/// The name a stored calibration (a scan's `calibration`) goes by in models and files: the
/// calibration scan that measured it, or where its numbers were stated.
pub fn calibration_name(c: &serde_json::Value) -> String {
    match c["calibration_scan_id"].as_i64() {
        Some(id) => format!(
            "calibration scan {id} on {}",
            c["instrument_id"].as_str().unwrap_or("?")
        ),
        None => c["solid_angle_from"]
            .as_str()
            .unwrap_or("stated")
            .to_string(),
    }
}

/// The calibration a scan's readings were normalised with, as pab-opto's calibration header
/// lines (`calibration`, `beam_current_a`, `dark_current_a`, `detector_solid_angle_sr`, and the
/// dark noise, the beam's relative noise and the reference's error where they were measured),
/// which the fit keeps in the model's metadata.
fn calibration_metadata(scan: &gonio_store::ScanRecord) -> Vec<(String, String)> {
    let Some(c) = &scan.calibration else {
        return Vec::new();
    };
    let num = |key: &str| c[key].as_f64();
    if let (Some(beam), Some(sr)) = (num("beam_current_a"), num("detector_solid_angle_sr")) {
        return gonio_core::pabopto::Calibration {
            name: calibration_name(c),
            beam_current_a: beam,
            dark_current_a: num("dark_current_a").unwrap_or(0.0),
            detector_solid_angle_sr: sr,
            dark_noise_a: num("dark_noise_a"),
            noise_relative: num("beam_noise_relative"),
            reference_relative_error: num("reference_relative_error"),
        }
        .metadata();
    }
    // Stated in gonio.toml: no beam of its own.
    let mut out = vec![("calibration".to_string(), calibration_name(c))];
    for key in [
        "dark_current_a",
        "detector_solid_angle_sr",
        "reference_relative_error",
    ] {
        if let Some(v) = num(key) {
            out.push((key.to_string(), format!("{v:e}")));
        }
    }
    out
}

/// The points of stored BSDF scans grouped per (incident direction, component), in measured
/// order, as one measurement set; the sample's record becomes each scan's header metadata.
async fn measurement_set(store: &Store, scan_ids: &[i64]) -> Result<MeasurementSet, Work> {
    let mut set = MeasurementSet {
        sample_name: None,
        scans: Vec::new(),
    };
    for &id in scan_ids {
        let scan = store
            .get_scan(id)
            .await?
            .ok_or_else(|| Work::Failed(format!("scan {id} does not exist")))?;
        if scan.state != ScanState::Completed {
            return Err(Work::Failed(format!("scan {id} is {}", scan.state)));
        }
        let (name, scans) = incident_scans(store, &scan).await?;
        if let Some(name) = name {
            set.sample_name.get_or_insert(name);
        }
        set.scans.extend(scans);
    }
    if set.scans.is_empty() {
        return Err(Work::Failed("the scans hold no BSDF points".into()));
    }
    Ok(set)
}

/// One stored BSDF scan's points as the fit reads them, per (incident direction, component)
/// with repeats merged, the sample's record and the calibration as each one's header metadata;
/// with the sample's name.
pub async fn incident_scans(
    store: &Store,
    scan: &gonio_store::ScanRecord,
) -> Result<(Option<String>, Vec<IncidentScan>), StoreError> {
    let id = scan.id;
    // The band the plan set the detector to (plans before bands were photopic).
    let band: SpectralBand = scan
        .plan
        .get("bsdf")
        .and_then(|p| p.get("band"))
        .and_then(|b| serde_json::from_value(b.clone()).ok())
        .unwrap_or_default();
    let partial = scan.plan["bsdf"]["partial"].as_bool().unwrap_or(false);
    let mut meta = vec![
        ("gonio_scan".to_string(), id.to_string()),
        ("instrument".to_string(), scan.instrument_id.clone()),
    ];
    meta.extend(calibration_metadata(scan));
    let mut name = None;
    if let Some(sid) = scan.sample_id
        && let Some(s) = store.get_sample(sid).await?
    {
        name = Some(s.sample.name.clone());
        meta.extend(crate::bsdf::sample_metadata(&s.sample));
    }
    let mut points: Vec<BsdfPoint> = Vec::new();
    for c in store.chunks(id).await? {
        if let ChunkPoints::Bsdf(p) = c.points {
            points.extend(p);
        }
    }
    let scans = incident_groups(&points)
        .into_iter()
        .map(|g| IncidentScan {
            component: g.component,
            theta_in_deg: g.theta_in_deg,
            phi_in_deg: g.phi_in_deg,
            band,
            colorimetry: Colorimetry::CieY,
            points: merge_repeats(g.points),
            metadata: meta.clone(),
            repairs: Repairs::default(),
            partial,
        })
        .collect();
    Ok((name, scans))
}
