-- Calibration of a goniophotometer: a scan of kind 'calibration' measures the unobstructed beam,
-- the dark current and (with a diffuse standard) the detector's solid angle, and keeps them in
-- calibration_json. A BSDF scan keeps the calibration its readings were normalised with in
-- calibration_json too, and the calibration scan it came from in calibration_scan_id (NULL when
-- the numbers came from gonio.toml or a simulated lab's own). Both are written once, when the
-- scan's first run starts.
ALTER TABLE scans ADD COLUMN calibration_scan_id BIGINT REFERENCES scans (id);
ALTER TABLE scans ADD COLUMN calibration_json TEXT;
