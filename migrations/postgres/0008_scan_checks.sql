-- What a BSDF scan's readings say of themselves, kept when the scan completes: per incident
-- direction and exit side the coverage of the exit hemisphere (the share within the sampling
-- radius of a reading, the largest gap and where), the readings' own hemispherical total, and
-- the physical bounds they break (a total above 1, T + R above 1), as JSON.
ALTER TABLE scans ADD COLUMN checks_json TEXT;
