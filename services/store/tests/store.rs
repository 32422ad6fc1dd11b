//! The store's story, told against SQLite and (when GONIO_TEST_POSTGRES_URL is set) PostgreSQL:
//! the same calls give the same answers on both.

use gonio_store::testing::stores;
use gonio_store::*;

fn sample() -> NewSample {
    NewSample {
        name: "Venetian blind 25 mm".into(),
        manufacturer: "Example Shades".into(),
        product: "VB-25 white".into(),
        thickness_mm: 2.5,
        openness: 0.12,
        device_type: "Venetian blind horizontal".into(),
        conductivity_w_per_mk: Some(0.15),
        emissivity_front: Some(0.8),
        emissivity_back: None,
        tir: Some(0.1),
        permeability_factor: None,
        same_both_sides: true,
    }
}

async fn a_scan(store: &Store, instrument: &str, points: i64) -> ScanRecord {
    store
        .create_scan(
            &NewScan {
                instrument_id: instrument.into(),
                sample_id: None,
                plan_id: None,
                kind: "bsdf".into(),
                plan: serde_json::json!({"incident": []}),
                points_total: points,
                calibration_scan_id: None,
            },
            None,
        )
        .await
        .unwrap()
        .unwrap()
}

fn bsdf_points(first: u32, n: u32) -> ChunkPoints {
    ChunkPoints::Bsdf(
        (first..first + n)
            .map(|i| BsdfPoint {
                incident_index: 0,
                theta_in_deg: 0.0,
                phi_in_deg: 0.0,
                theta_out_deg: f64::from(i),
                phi_out_deg: 90.0,
                bsdf_per_sr: 0.3,
            })
            .collect(),
    )
}

#[tokio::test]
async fn samples_instruments_and_plans_round_trip() {
    for (db, store) in stores("samples").await {
        let s = store.create_sample(&sample(), None).await.unwrap().unwrap();
        assert_eq!(store.get_sample(s.id).await.unwrap().unwrap(), s, "{db}");
        assert_eq!(
            store.list_samples(Page::ALL).await.unwrap().len(),
            1,
            "{db}"
        );
        store
            .upsert_instrument(
                "gonio-1",
                "goniophotometer",
                "sim://goniophotometer",
                &serde_json::json!({"speed": 50}),
            )
            .await
            .unwrap();
        store
            .upsert_instrument(
                "gonio-1",
                "goniophotometer",
                "sim://goniophotometer",
                &serde_json::json!({"speed": 60}),
            )
            .await
            .unwrap();
        store
            .set_instrument_state("gonio-1", "idle", None)
            .await
            .unwrap();
        let i = store.get_instrument("gonio-1").await.unwrap().unwrap();
        assert_eq!(
            (i.state.as_str(), i.settings["speed"].as_i64()),
            ("idle", Some(60)),
            "{db}"
        );
        let p = store
            .create_plan("quick", &serde_json::json!({"a": 1}), 12, None)
            .await
            .unwrap()
            .unwrap();
        assert_eq!(store.get_plan(p.id).await.unwrap().unwrap(), p, "{db}");
    }
}

/// Optional reals in every order of null and not, many times over the pool's connections: a
/// statement first prepared for a null must take a number later (and the smallest subnormal
/// and the largest double come back as they went in).
#[tokio::test]
async fn optional_reals_are_stored_whatever_came_before_them() {
    for (db, store) in stores("optional-reals").await {
        for i in 0..24 {
            let mut s = sample();
            let v = [None, Some(0.5), Some(5e-324), Some(f64::MAX)][i % 4];
            s.conductivity_w_per_mk = v;
            s.emissivity_front = if i % 3 == 0 { None } else { Some(1e-300) };
            let made = store.create_sample(&s, None).await.unwrap().unwrap();
            let back = store.get_sample(made.id).await.unwrap().unwrap();
            assert_eq!(back.sample.conductivity_w_per_mk, v, "{db} {i}");
            assert_eq!(back.sample.emissivity_front, s.emissivity_front, "{db} {i}");
        }
    }
}

#[tokio::test]
async fn a_run_commits_chunks_with_checkpoints_and_fences_a_stale_run() {
    for (db, store) in stores("chunks").await {
        store
            .upsert_instrument(
                "g",
                "goniophotometer",
                "sim://goniophotometer",
                &serde_json::json!({}),
            )
            .await
            .unwrap();
        let scan = a_scan(&store, "g", 20).await;
        let claim = store.claim_next("g").await.unwrap().expect("claimed");
        assert_eq!((claim.scan.id, claim.attempt), (scan.id, 1), "{db}");
        assert!(
            store.claim_next("g").await.unwrap().is_none(),
            "{db}: one run per instrument"
        );
        store
            .append_chunk(scan.id, claim.run_id, 0, 0, &bsdf_points(0, 8), None, None)
            .await
            .unwrap();
        // A chunk out of sequence, or a second delivery of the same one, is refused.
        assert!(
            matches!(
                store
                    .append_chunk(scan.id, claim.run_id, 0, 0, &bsdf_points(0, 8), None, None)
                    .await,
                Err(StoreError::Fenced { .. })
            ),
            "{db}"
        );
        // The process dies here; at the next start the scan is found interrupted.
        assert!(
            store
                .recover_interrupted(&["elsewhere".into()])
                .await
                .unwrap()
                .is_empty(),
            "{db}: another host's scans are not touched"
        );
        let recovered = store.recover_interrupted(&["g".into()]).await.unwrap();
        assert_eq!(recovered.len(), 1, "{db}");
        assert_eq!(
            (recovered[0].state, recovered[0].chunks_done),
            (ScanState::Queued, 1),
            "{db}"
        );
        assert!(
            recovered[0]
                .reason
                .as_deref()
                .unwrap()
                .contains("interrupted"),
            "{db}"
        );
        // The old run can no longer write.
        assert!(
            matches!(
                store
                    .append_chunk(scan.id, claim.run_id, 1, 8, &bsdf_points(8, 8), None, None)
                    .await,
                Err(StoreError::Fenced { .. })
            ),
            "{db}"
        );
        let again = store.claim_next("g").await.unwrap().unwrap();
        assert_eq!((again.attempt, again.scan.chunks_done), (2, 1), "{db}");
        // The run knows better than the plan how many points are still to come: a peak's
        // patch adds 8, and then some of its exits turn out unreachable.
        let grown = store
            .append_chunk(
                scan.id,
                again.run_id,
                1,
                8,
                &bsdf_points(8, 8),
                None,
                Some(8),
            )
            .await
            .unwrap();
        assert_eq!((grown.points_done, grown.points_total), (16, 24), "{db}");
        let last = store
            .append_chunk(
                scan.id,
                again.run_id,
                2,
                16,
                &bsdf_points(16, 4),
                None,
                Some(0),
            )
            .await
            .unwrap();
        assert_eq!((last.points_done, last.points_total), (20, 20), "{db}");
        let done = store
            .finish_run(scan.id, again.run_id, ScanState::Completed, None)
            .await
            .unwrap();
        assert_eq!(
            (done.state, done.points_done),
            (ScanState::Completed, 20),
            "{db}"
        );
        let chunks = store.chunks(scan.id).await.unwrap();
        let thetas: Vec<f64> = chunks
            .iter()
            .flat_map(|c| match &c.points {
                ChunkPoints::Bsdf(p) => p.iter().map(|p| p.theta_out_deg).collect::<Vec<_>>(),
                ChunkPoints::Meter(_) => vec![],
            })
            .collect();
        assert_eq!(
            thetas,
            (0..20).map(f64::from).collect::<Vec<_>>(),
            "{db}: no point lost or duplicated"
        );
        let runs = store.runs(scan.id).await.unwrap();
        assert_eq!(runs.len(), 2, "{db}");
        assert_eq!(runs[0].exit_status.as_deref(), Some("interrupted"), "{db}");
        assert_eq!(runs[1].exit_status.as_deref(), Some("completed"), "{db}");
        // The event log numbers events 1, 2, 3 ... with no gap.
        let events = store.events_after(scan.id, 0, 1000).await.unwrap();
        assert!(
            events
                .iter()
                .enumerate()
                .all(|(i, e)| e.seq == i as i64 + 1),
            "{db}"
        );
        assert_eq!(
            store.events_after(scan.id, 3, 2).await.unwrap()[0].seq,
            4,
            "{db}"
        );
    }
}

#[tokio::test]
async fn controls_queue_order_history_and_pagination() {
    for (db, store) in stores("queue").await {
        store
            .upsert_instrument(
                "g",
                "goniophotometer",
                "sim://goniophotometer",
                &serde_json::json!({}),
            )
            .await
            .unwrap();
        let ids: Vec<i64> = {
            let mut v = vec![];
            for _ in 0..5 {
                v.push(a_scan(&store, "g", 4).await.id);
            }
            v
        };
        let q = store.move_in_queue(ids[4], 0).await.unwrap();
        assert_eq!(
            q.iter().map(|s| s.id).collect::<Vec<_>>(),
            vec![ids[4], ids[0], ids[1], ids[2], ids[3]],
            "{db}"
        );
        // A waiting scan changes at once; a running one takes the request at its next checkpoint.
        assert_eq!(
            store
                .request_control(ids[1], Control::Pause)
                .await
                .unwrap()
                .state,
            ScanState::Paused,
            "{db}"
        );
        assert_eq!(
            store.resume(ids[1]).await.unwrap().state,
            ScanState::Queued,
            "{db}"
        );
        assert_eq!(
            store
                .request_control(ids[2], Control::Abort)
                .await
                .unwrap()
                .state,
            ScanState::Aborted,
            "{db}"
        );
        assert!(
            matches!(
                store.request_control(ids[2], Control::Pause).await,
                Err(StoreError::Conflict { .. })
            ),
            "{db}"
        );
        let claim = store.claim_next("g").await.unwrap().unwrap();
        assert_eq!(claim.scan.id, ids[4], "{db}: the moved scan runs first");
        let r = store.request_control(ids[4], Control::Stop).await.unwrap();
        assert_eq!(
            (r.state, r.control),
            (ScanState::Running, Some(Control::Stop)),
            "{db}"
        );
        store
            .finish_run(
                ids[4],
                claim.run_id,
                ScanState::Stopped,
                Some("stop requested"),
            )
            .await
            .unwrap();
        let h = store.history(None, 10).await.unwrap();
        assert_eq!(
            h.iter().map(|s| s.id).collect::<Vec<_>>(),
            vec![ids[4], ids[2]],
            "{db}"
        );
        // Cursor pagination: pages of two, newest first, no overlap, nothing missed.
        let mut seen = vec![];
        let mut cursor = None;
        loop {
            let page = store
                .list_scans(None, Page::newest(cursor, 2))
                .await
                .unwrap();
            if page.is_empty() {
                break;
            }
            cursor = page.last().map(|s| s.id);
            seen.extend(page.iter().map(|s| s.id));
        }
        assert_eq!(seen, ids.iter().rev().copied().collect::<Vec<_>>(), "{db}");
        let queued = store
            .list_scans(Some(ScanState::Queued), Page::newest(None, 10))
            .await
            .unwrap();
        assert_eq!(queued.len(), 3, "{db}");
    }
}

#[tokio::test]
async fn idempotency_keys_tokens_and_artifacts() {
    for (db, store) in stores("idem").await {
        store
            .upsert_instrument(
                "g",
                "goniophotometer",
                "sim://goniophotometer",
                &serde_json::json!({}),
            )
            .await
            .unwrap();
        let token = store
            .create_token("ci", "hash-1", "gsk_ab", "read operate", None)
            .await
            .unwrap();
        // An expiry, a last use kept to the minute, and the list.
        let soon = store
            .create_token("short", "hash-2", "gsk_cd", "read", Some(1_000))
            .await
            .unwrap();
        let short = store.get_token(soon).await.unwrap().unwrap();
        assert!(short.live_at(999) && !short.live_at(1_000), "{db}");
        store.touch_token(token, 5_000_000).await.unwrap();
        store.touch_token(token, 5_030_000).await.unwrap();
        assert_eq!(
            store.get_token(token).await.unwrap().unwrap().last_used_ms,
            Some(5_000_000),
            "{db}: a second use within the minute writes nothing"
        );
        store.touch_token(token, 5_060_000).await.unwrap();
        assert_eq!(
            store.get_token(token).await.unwrap().unwrap().last_used_ms,
            Some(5_060_000),
            "{db}"
        );
        let names: Vec<String> = store
            .list_tokens(Page::ALL)
            .await
            .unwrap()
            .into_iter()
            .map(|t| t.name)
            .collect();
        assert_eq!(names, ["ci", "short"], "{db}");
        assert_eq!(
            store.token_by_hash("hash-1").await.unwrap().unwrap().scopes,
            "read operate",
            "{db}"
        );
        assert!(store.token_by_hash("nope").await.unwrap().is_none(), "{db}");
        let new = NewScan {
            instrument_id: "g".into(),
            sample_id: None,
            plan_id: None,
            kind: "bsdf".into(),
            plan: serde_json::json!({}),
            points_total: 3,
            calibration_scan_id: None,
        };
        let key = IdempotencyWrite {
            token_id: token,
            key: "k1".into(),
            fingerprint: "f1".into(),
            status: 202,
        };
        let first = store.create_scan(&new, Some(&key)).await.unwrap().unwrap();
        let second = store
            .create_scan(&new, Some(&key))
            .await
            .unwrap()
            .unwrap_err();
        assert_eq!(second.response["scan_id"].as_i64(), Some(first.id), "{db}");
        assert_eq!(
            store
                .list_scans(None, Page::newest(None, 10))
                .await
                .unwrap()
                .len(),
            1,
            "{db}: nothing written twice"
        );
        assert!(store.revoke_token(token).await.unwrap(), "{db}");
        assert!(
            store
                .token_by_hash("hash-1")
                .await
                .unwrap()
                .unwrap()
                .revoked_ms
                .is_some(),
            "{db}"
        );
        assert!(!store.revoke_token(token).await.unwrap(), "{db}: once");
        let sha = store
            .put_artifact("text/csv", "scan 1", b"t_ms,value\n")
            .await
            .unwrap();
        assert_eq!(
            store
                .put_artifact("text/csv", "scan 1", b"t_ms,value\n")
                .await
                .unwrap(),
            sha,
            "{db}"
        );
        assert_eq!(
            store.get_artifact(&sha).await.unwrap().unwrap().bytes,
            b"t_ms,value\n",
            "{db}"
        );
    }
}
