//! The scheduler: hands each free instrument the next queued scan for it, so several instruments
//! run at once, one scan each. The queue is in the store (claimed there, fenced by run), so what
//! runs survives a restart; the scheduler only decides when to look: when woken (a scan queued,
//! resumed, moved; an instrument freed) and every half second.

use crate::instruments::Lab;
use gonio_store::Store;
use std::time::Duration;

const POLL: Duration = Duration::from_millis(500);

pub async fn run(store: Store, lab: Lab) {
    let wake = lab.wake_handle();
    loop {
        if lab.is_stopping() {
            return;
        }
        for id in lab.ids() {
            if lab.is_busy(&id) || lab.is_stopping() {
                continue;
            }
            match store.claim_next(&id).await {
                Ok(Some(claim)) => {
                    let scan = claim.scan.id;
                    tracing::info!(scan_id = scan, instrument = %id, run_id = claim.run_id, attempt = claim.attempt, "scan starts");
                    if !lab.dispatch(claim.clone()).await {
                        tracing::error!(instrument = %id, "actor gone; the scan fails");
                        let _ = store
                            .finish_run(
                                scan,
                                claim.run_id,
                                gonio_store::ScanState::Failed,
                                Some("instrument actor stopped"),
                            )
                            .await;
                    }
                }
                Ok(None) => {}
                Err(e) => tracing::warn!(instrument = %id, error = %e, "claim failed"),
            }
        }
        let _ = tokio::time::timeout(POLL, wake.notified()).await;
    }
}
