-- The checkpoint a resumed run starts from, written in the same transaction as the chunk it
-- follows: {"incident": i, "points_in_incident": n, "incident_complete": bool} for BSDF scans.
ALTER TABLE scans ADD COLUMN checkpoint_json TEXT;
