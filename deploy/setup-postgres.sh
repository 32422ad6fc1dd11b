#!/usr/bin/env bash
# Creates the lab's PostgreSQL role and database for gonio (run once, as a PostgreSQL superuser,
# on the database host). The schema itself is applied by the first `gonio serve` or
# `gonio worker` that connects (the migrations are embedded in the binary).
#
#   deploy/setup-postgres.sh [database] [role]      (defaults: gonio gonio)
#   PGHOST=db.lab.example PGUSER=postgres deploy/setup-postgres.sh
set -euo pipefail
db="${1:-gonio}"
role="${2:-gonio}"
case "$db$role" in
    *[!a-z0-9_]*) echo "database and role names: lower-case letters, digits, _" >&2; exit 2 ;;
esac
psql -v ON_ERROR_STOP=1 -d postgres <<SQL
DO \$\$
BEGIN
    IF NOT EXISTS (SELECT FROM pg_roles WHERE rolname = '$role') THEN
        CREATE ROLE $role LOGIN;
    END IF;
END
\$\$;
SQL
if ! psql -tAc "SELECT 1 FROM pg_database WHERE datname = '$db'" -d postgres | grep -q 1; then
    psql -v ON_ERROR_STOP=1 -d postgres -c "CREATE DATABASE $db OWNER $role"
fi
psql -v ON_ERROR_STOP=1 -d "$db" -c "GRANT ALL ON SCHEMA public TO $role"
cat <<TXT
database $db owned by $role is ready. Set a password (ALTER ROLE $role PASSWORD '...') or
allow the lab's hosts in pg_hba.conf, then point every host at it:
  gonio.toml:        database = "postgres://$role@$(hostname -f 2>/dev/null || hostname)/$db"
  /etc/gonio/worker.env: GONIO_DATABASE=postgres://$role@$(hostname -f 2>/dev/null || hostname)/$db
TXT
