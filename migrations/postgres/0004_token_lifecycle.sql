-- Token lifecycle: an optional expiry, and when a token was last used (kept to the minute: a
-- request writes it only when the stored time is a minute old).
ALTER TABLE tokens ADD COLUMN expires_ms BIGINT;
ALTER TABLE tokens ADD COLUMN last_used_ms BIGINT;
